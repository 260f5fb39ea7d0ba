# One evolutionary run as a RayJob on the RayCluster of raycluster.yaml (clusterSelector).
#   kubectl apply -f deploy/kuberay/rayjob.yaml
#   kubectl logs -f job/aiea-walker-s0     # the submitter streams the run's log
# The code is in the image, so no working_dir is uploaded. The archive path is absolute and on
# the head's volume: a relative --archive is refused under a Ray job (workers/job.py).
# No entrypoint resources: then Ray runs the driver on the head, where /data is mounted.
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: aiea-walker-s0
  labels:
    app.kubernetes.io/name: aiea-service
spec:
  clusterSelector:
    ray.io/cluster: aiea
  submissionMode: K8sJobMode
  entrypoint: >-
    python -m workers.job run --task Walker-v0 --algorithm aiea --seed 0 --pop-size 20
    --max-evals 100 --run-id walker-aiea-s0 --pool-size 4 --archive /data/aiea-runs --json
  runtimeEnvYAML: |
    env_vars:
      RAY_USAGE_STATS_ENABLED: "0"
  activeDeadlineSeconds: 172800
  submitterPodTemplate:
    spec:
      restartPolicy: Never
      containers:
        - name: ray-job-submitter
          image: aiea-service:ray2.60.1-py3.11
