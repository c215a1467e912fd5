# Snell render workers: scale with `kubectl scale deployment/snell-worker --replicas=N`.
# Image: docker build -f deploy/Dockerfile --target worker -t snell-worker .
# Secret (deploy/secrets.sh makes it): snell-worker (token: the worker token).
# Its size: the render threads are its CPU limit (passed in by the downward
# API), and --memory-budget, what its scene, mesh and photon-map caches may
# hold, is half its memory limit: the other half is for rendering (scene
# builds, photon tracing, gRPC messages). That is the worker's own default
# share of a container's limit, written out so the coordinator's admission of
# photon-map jobs and this limit visibly agree (tests/deploy/ checks the two).
# Requests equal limits, so the pod is Guaranteed and is not the first to go
# under memory pressure.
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
      # No probes: a worker serves nothing, and one that stops heartbeating
      # loses its leases to others, so restarting it would add nothing.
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
          args:
            - --coordinator
            - snell-grpc:50051
            - --threads
            - $(WORKER_CPUS)
            - --memory-budget
            - 2Gi  # half of limits.memory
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
