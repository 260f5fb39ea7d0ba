# A long-lived RayCluster for aiea-service (KubeRay operator >= 1.1, apiVersion ray.io/v1).
#   kubectl create secret generic aiea-api-token --from-literal=token="$(openssl rand -hex 32)"
#   kubectl apply -f deploy/kuberay/archive-pvc.yaml -f deploy/kuberay/raycluster.yaml \
#                 -f deploy/kuberay/coordinator-service.yaml
# Head pod: the Ray head (run drivers of `ray job submit`, simulator pools) and, beside it, the
# coordinator (`aiea serve`: REST API, event streams, dashboard) as a second container from the
# same image. Both mount the archive volume (/data); the coordinator joins the head's Ray through
# RAY_ADDRESS, which needs the head's processes (shareProcessNamespace), its session directory
# (/tmp/ray) and its object store (/dev/shm) shared between the two containers (deploy/README.md).
# Workers: the PPO trainings (1 CPU each); they need no volume.
apiVersion: ray.io/v1
kind: RayCluster
metadata:
  name: aiea
  labels:
    app.kubernetes.io/name: aiea-service
spec:
  rayVersion: "2.60.1"
  enableInTreeAutoscaling: true
  headGroupSpec:
    serviceType: ClusterIP
    rayStartParams:
      dashboard-host: "0.0.0.0"
      # 3 logical CPUs on the head: room for the coordinator's simulator pool (up to 8 actors of
      # 0.25 CPU) and one Ray job's pool of 4, so the PPO tasks (1 CPU) go to the workers.
      num-cpus: "3"
      disable-usage-stats: "true"
      # failure detection in seconds, not minutes (docs/hardening.md, "Partitions": what it costs)
      system-config: '{"health_check_period_ms":2000,"health_check_timeout_ms":3000,"health_check_failure_threshold":5,"grpc_client_keepalive_time_ms":10000,"grpc_client_keepalive_timeout_ms":5000}'
    template:
      metadata:
        labels:
          app.kubernetes.io/name: aiea-service
          app.kubernetes.io/component: head
      spec:
        # A Ray driver finds its node's raylet by listing local processes: the coordinator must
        # see the ray-head container's processes.
        shareProcessNamespace: true
        containers:
          - name: ray-head  # KubeRay's Ray container comes first
            image: aiea-service:ray2.60.1-py3.11
            imagePullPolicy: IfNotPresent
            env:
              - name: RAY_USAGE_STATS_ENABLED
                value: "0"
            ports:
              - containerPort: 6379
                name: gcs
              - containerPort: 8265
                name: dashboard
              - containerPort: 10001
                name: client
            resources:
              requests: {cpu: "3", memory: 8Gi}
              limits: {cpu: "3", memory: 8Gi}
            volumeMounts:
              - name: archive
                mountPath: /data
              - name: dshm
                mountPath: /dev/shm
              - name: ray-tmp
                mountPath: /tmp/ray
          - name: aiea-coordinator
            image: aiea-service:ray2.60.1-py3.11
            imagePullPolicy: IfNotPresent
            # `aiea serve` (tests/workers/test_deploy.py checks these flags against its parser).
            # 0.0.0.0: the Service reaches the pod's IP; the Host check below is what limits names.
            command: ["aiea", "serve", "--host", "0.0.0.0", "--port", "8000", "--archive", "/data/aiea-runs",
                      "--max-concurrent", "2"]
            env:
              - name: POD_NAMESPACE
                valueFrom:
                  fieldRef: {fieldPath: metadata.namespace}
              # Join the head's Ray (never a private instance): the GCS in this pod.
              - name: RAY_ADDRESS
                value: "127.0.0.1:6379"
              - name: RAY_USAGE_STATS_ENABLED
                value: "0"
              - name: AIEA_API_TOKEN  # the bearer token of POSTs
                valueFrom:
                  secretKeyRef: {name: aiea-api-token, key: token}
              # The Host names clients may use (loopback names are always allowed): the Service's
              # names in this namespace and the Ingress's host (coordinator-ingress.yaml).
              - name: AIEA_ALLOWED_HOSTS
                value: >-
                  aiea-coordinator,aiea-coordinator.$(POD_NAMESPACE),aiea-coordinator.$(POD_NAMESPACE).svc,aiea-coordinator.$(POD_NAMESPACE).svc.cluster.local,aiea.example.com
            ports:
              - containerPort: 8000
                name: http
            # /api/health answers once the coordinator has joined Ray and resumed its runs. The
            # probe sends a loopback Host (the kubelet's default, the pod IP, is not an allowed name).
            startupProbe:
              httpGet:
                path: /api/health
                port: http
                httpHeaders: [{name: Host, value: localhost}]
              periodSeconds: 5
              failureThreshold: 60  # up to 5 min for the head's Ray and the resumes
            readinessProbe:
              httpGet:
                path: /api/health
                port: http
                httpHeaders: [{name: Host, value: localhost}]
              periodSeconds: 10
              timeoutSeconds: 5
              failureThreshold: 3
            livenessProbe:
              httpGet:
                path: /api/health
                port: http
                httpHeaders: [{name: Host, value: localhost}]
              periodSeconds: 20
              timeoutSeconds: 5
              failureThreshold: 6  # 2 min unresponsive: restart the container (it resumes its runs)
            resources:
              requests: {cpu: "1", memory: 2Gi}
              limits: {cpu: "2", memory: 4Gi}
            volumeMounts:
              - name: archive
                mountPath: /data
              - name: dshm
                mountPath: /dev/shm
              - name: ray-tmp
                mountPath: /tmp/ray
        volumes:
          - name: archive
            persistentVolumeClaim:
              claimName: aiea-archive
          - name: dshm  # Ray's object store lives in /dev/shm (a container's default is 64 MB)
            emptyDir: {medium: Memory, sizeLimit: 2Gi}
          - name: ray-tmp  # the head's session directory (sockets, logs), shared with the coordinator
            emptyDir: {}
  workerGroupSpecs:
    - groupName: ppo
      replicas: 2
      minReplicas: 0
      maxReplicas: 16
      rayStartParams:
        disable-usage-stats: "true"
      template:
        spec:
          containers:
            - name: ray-worker
              image: aiea-service:ray2.60.1-py3.11
              imagePullPolicy: IfNotPresent
              env:
                - name: RAY_USAGE_STATS_ENABLED
                  value: "0"
              lifecycle:
                preStop:
                  exec:
                    command: ["/bin/sh", "-c", "ray stop"]
              resources:
                requests: {cpu: "4", memory: 8Gi}
                limits: {cpu: "4", memory: 8Gi}
              volumeMounts:
                - name: dshm
                  mountPath: /dev/shm
          volumes:
            - name: dshm
              emptyDir: {medium: Memory, sizeLimit: 2Gi}
