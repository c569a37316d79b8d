# deploy/k8s/nats-values.yaml: values for the official NATS Helm chart
# (repository https://nats-io.github.io/k8s/helm/charts/, chart nats/nats,
# version 1.x, whose values put the server's settings under `config`), for
# gestus's cluster:
#
#   helm repo add nats https://nats-io.github.io/k8s/helm/charts/
#   helm install nats nats/nats --version '^1.0.0' -f deploy/k8s/nats-values.yaml
#
# The release name `nats` makes the Service nats:4222 that deployment.yaml
# points GESTUS_NATS at.
config:
  jetstream:
    # gestus's directory is two JetStream key-value buckets
    # (gestus_sessions, gestus_nodes), memory storage.
    enabled: true
    memoryStore:
      enabled: true
      # A few hundred bytes per session and per node.
      maxSize: 64Mi
    # No file storage, so no PersistentVolumeClaim.
    fileStore:
      enabled: false

container:
  merge:
    resources:
      requests:
        cpu: 100m
        memory: 128Mi
      limits:
        memory: 256Mi
