# Snell render workers: scale with `kubectl scale deployment/snell-worker --replicas=N`.
# Image: docker build -f deploy/Dockerfile --target worker -t snell-worker .
# Secret (deploy/secrets.sh makes it): snell-worker (token: the worker token).
# The container's limits are the one source of its size: the render threads
# are its CPU limit and --memory-budget (what the worker's scene, mesh and
# photon-map caches are sized from) is its memory limit, both passed in by the
# downward API. Requests equal limits, so the pod is Guaranteed and is not the
# first to go under memory pressure.
# Validated offline by tests/deploy/; not run on a cluster here (no container
# engine on the machines this was written on).
# Workers outside the cluster can join through a published gRPC port, with TLS
# (SNELL_TLS_CERT_FILE / SNELL_TLS_KEY_FILE on the coordinators) and the
# worker token: snell-worker --coordinator HOST:50051 --token-file FILE
apiVersion: apps/v1
kind: Deployment
metadata:
  name: snell-worker
  labels: {app: snell, component: worker}
spec:
  replicas: 4
  selector:
    matchLabels: {app: snell, component: worker}
  template:
    metadata:
      labels: {app: snell, component: worker}
    spec:
      # On SIGTERM a worker finishes its tile or hands it back after --grace-s;
      # a worker killed anyway loses nothing: its lease is reclaimed.
      terminationGracePeriodSeconds: 30
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001}
      containers:
        - name: worker
          image: snell-worker:latest
          env:
            - name: SNELL_WORKER_TOKEN
              valueFrom: {secretKeyRef: {name: snell-worker, key: token}}
            - name: WORKER_CPUS
              valueFrom: {resourceFieldRef: {containerName: worker, resource: limits.cpu}}
            - name: WORKER_MEMORY_BYTES
              valueFrom: {resourceFieldRef: {containerName: worker, resource: limits.memory}}
          args:
            - --coordinator
            - snell-grpc:50051
            - --threads
            - $(WORKER_CPUS)
            - --memory-budget
            - $(WORKER_MEMORY_BYTES)
            - --grace-s
            - "20"
          resources:
            requests: {cpu: "2", memory: 4Gi}
            limits: {cpu: "2", memory: 4Gi}
          volumeMounts:
            - {name: tmp, mountPath: /tmp}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
      volumes:
        - name: tmp
          emptyDir: {sizeLimit: 256Mi}
