# deploy/k8s/service.yaml: one address, port 8040, for every gestus pod.
# Kubernetes spreads connections over the ready pods; no session affinity is
# needed, as a subscriber works on any pod. Expose it with the ingress or
# gateway of your cluster (docs/deploy.md says what it must pass).
apiVersion: v1
kind: Service
metadata:
  name: gestus
  labels:
    app.kubernetes.io/name: gestus
spec:
  selector:
    app.kubernetes.io/name: gestus
  ports:
    - name: http
      port: 8040
      targetPort: http
