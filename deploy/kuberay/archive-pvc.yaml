# The run archive: a persistent volume mounted on the head pod at /data (deploy/README.md).
# ReadWriteOnce is enough: only the run drivers write it, and they run on the head.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: aiea-archive
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 50Gi
