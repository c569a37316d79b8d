# deploy/k8s/kustomization.yaml: the gestus manifests of the Kubernetes
# deployment, applied together with `kubectl apply -k deploy/k8s` after NATS
# (nats-values.yaml beside this file is Helm's, not a manifest, so it is not
# listed). docs/deploy.md has the whole procedure.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization

resources:
  - deployment.yaml
  - service.yaml
  - pdb.yaml

# The ConfigMap gestus reads its settings from, made of gestus.toml. Its name
# gets a hash of the contents, so changing gestus.toml rolls the pods.
configMapGenerator:
  - name: gestus-config
    files:
      - gestus.toml

# The image the Dockerfile builds, where you pushed it: change these two
# (or `kustomize edit set image gestus=REGISTRY/gestus:TAG`).
images:
  - name: gestus
    newName: registry.example.org/gestus
    newTag: "0.1.0"
