# A long-lived RayCluster for aiea-service (KubeRay operator >= 1.1, apiVersion ray.io/v1).
#   kubectl apply -f deploy/kuberay/archive-pvc.yaml -f deploy/kuberay/raycluster.yaml
# Head: the run drivers (one per `ray job submit`) and the simulator pools; it holds the archive
# volume (/data). Workers: the PPO trainings (1 CPU each); they need no volume.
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
      # 1 logical CPU on the head: room for a pool of 4 simulator actors (0.25 CPU each), so
      # the PPO tasks (1 CPU) are scheduled on the workers.
      num-cpus: "1"
      disable-usage-stats: "true"
    template:
      spec:
        containers:
          - name: ray-head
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
              requests: {cpu: "2", memory: 8Gi}
              limits: {cpu: "2", memory: 8Gi}
            volumeMounts:
              - name: archive
                mountPath: /data
              - name: dshm
                mountPath: /dev/shm
        volumes:
          - name: archive
            persistentVolumeClaim:
              claimName: aiea-archive
          - name: dshm  # Ray's object store lives in /dev/shm (a container's default is 64 MB)
            emptyDir: {medium: Memory, sizeLimit: 2Gi}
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
