# deploy/k8s/deployment.yaml: two gestus nodes of one cluster, each pod a
# node named after itself, all joined through the NATS that the official Helm
# chart installs (nats-values.yaml). Applied with the rest of
# kustomization.yaml; docs/deploy.md explains the choices.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: gestus
  labels:
    app.kubernetes.io/name: gestus
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: gestus
  strategy:
    type: RollingUpdate
    rollingUpdate:
      # A new pod is ready before an old one drains.
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gestus
      annotations:
        # For a Prometheus that discovers pods by these annotations; scrape
        # every pod, as each one counts its own sessions and traffic.
        prometheus.io/scrape: "true"
        prometheus.io/port: "8040"
        prometheus.io/path: /metrics
    spec:
      # preStop (3 s) + [server] shutdown_deadline_s (25 s, gestus.toml) +
      # time to exit. Past it the kubelet kills the container.
      terminationGracePeriodSeconds: 35
      # One pod per machine where there are machines enough: a machine lost
      # then takes only its own pod's sessions.
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: gestus
      securityContext:
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: gestus
          image: gestus
          command:
            - gestus
            - serve
            - --listen
            - 0.0.0.0:8040
            - --config
            - /etc/gestus/k8s/gestus.toml
          env:
            # The node name: the pod's own, unique among the Deployment's
            # pods (lowercase letters, digits and '-', under 64 characters).
            - name: GESTUS_NODE
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            # The Service of the Helm release `nats` in this namespace
            # (from another namespace: nats://nats.NAMESPACE.svc:4222).
            - name: GESTUS_NATS
              value: nats://nats:4222
            # From the Secret `gestus` when it exists (docs/deploy.md);
            # without it, no token and no admin routes.
            - name: GESTUS_TOKEN
              valueFrom:
                secretKeyRef:
                  name: gestus
                  key: token
                  optional: true
            - name: GESTUS_ADMIN_TOKEN
              valueFrom:
                secretKeyRef:
                  name: gestus
                  key: admin_token
                  optional: true
          ports:
            - name: http
              containerPort: 8040
          # /healthz answers 200 `ok`, or 200 `degraded: …` while NATS is
          # unreachable: the pod still serves its own sessions then, so it
          # stays ready. After SIGTERM it stops accepting, and the probe
          # fails.
          readinessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
          # Slow to give up: restarting a pod ends all its sessions, so a
          # busy pod that answers late is not killed for it.
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 5
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          lifecycle:
            # Leaves the Service's endpoints time to drop the pod before
            # gestus stops accepting, so that no new connection is sent to a
            # pod that would refuse it.
            preStop:
              exec:
                command: ["sleep", "3"]
          resources:
            # A core for max_sessions = 300 realtime sessions (gestus.toml);
            # about 200 KiB each plus the model and the runtime.
            requests:
              cpu: "1"
              memory: 256Mi
            # No CPU limit: throttling makes every session's frames late
            # together; max_sessions bounds the load instead.
            limits:
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
            # gestus writes only recordings ([record] dir, off here); to
            # record, mount a volume there.
            readOnlyRootFilesystem: true
          volumeMounts:
            - name: config
              mountPath: /etc/gestus/k8s
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: gestus-config
