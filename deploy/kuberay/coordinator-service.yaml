# The coordinator's Service: port 8000 of the head pod's `aiea-coordinator` container
# (raycluster.yaml). ClusterIP: reach it with `kubectl port-forward svc/aiea-coordinator 8000:8000`
# or through the example Ingress (coordinator-ingress.yaml). Its name is one of the Host names
# the coordinator accepts (AIEA_ALLOWED_HOSTS in raycluster.yaml).
apiVersion: v1
kind: Service
metadata:
  name: aiea-coordinator
  labels:
    app.kubernetes.io/name: aiea-service
    app.kubernetes.io/component: coordinator
spec:
  type: ClusterIP
  # KubeRay labels the head pod of RayCluster "aiea" with these two.
  selector:
    ray.io/cluster: aiea
    ray.io/node-type: head
  ports:
    - name: http
      port: 8000
      targetPort: http
      protocol: TCP
