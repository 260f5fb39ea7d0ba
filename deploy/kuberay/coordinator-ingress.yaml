# An example Ingress for the coordinator, TLS-terminated (ingress-nginx; adapt the class and the
# annotations to your controller). Replace aiea.example.com here AND in AIEA_ALLOWED_HOSTS
# (raycluster.yaml): the coordinator refuses Host names it was not given.
#   kubectl create secret tls aiea-tls --cert=tls.crt --key=tls.key   # or let cert-manager make it
#   kubectl apply -f deploy/kuberay/coordinator-ingress.yaml
# The API token travels in the Authorization header (and the dashboard's first URL): use TLS.
apiVersion: networking.k8s.io/v1
kind: Ingress
metadata:
  name: aiea-coordinator
  labels:
    app.kubernetes.io/name: aiea-service
    app.kubernetes.io/component: coordinator
  annotations:
    # Server-Sent Events (/api/events, /api/runs/{id}/events): no buffering, long-lived reads.
    nginx.ingress.kubernetes.io/proxy-buffering: "off"
    nginx.ingress.kubernetes.io/proxy-read-timeout: "3600"
    nginx.ingress.kubernetes.io/ssl-redirect: "true"
    # cert-manager.io/cluster-issuer: letsencrypt   # if cert-manager issues aiea-tls
spec:
  ingressClassName: nginx
  tls:
    - hosts: [aiea.example.com]
      secretName: aiea-tls
  rules:
    - host: aiea.example.com
      http:
        paths:
          - path: /
            pathType: Prefix
            backend:
              service:
                name: aiea-coordinator
                port:
                  name: http
