# deploy/k8s/pdb.yaml: a voluntary disruption (a machine drained for
# maintenance) takes at most one gestus pod at a time, so one node keeps
# serving while the other drains.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: gestus
  labels:
    app.kubernetes.io/name: gestus
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: gestus
