# Snell render workers: scale with `kubectl scale deployment/snell-worker --replicas=N`.
# NOT TESTED here (no cluster or Docker engine on the machine this was written on).
# Image: docker build -f deploy/Dockerfile --target worker -t snell-worker .
# Workers outside the cluster join through the coordinator Service's gRPC port
# (expose it with a LoadBalancer or NodePort on a trusted network: no auth/TLS):
#   snell-worker --coordinator HOST:50051 --threads N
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
      containers:
        - name: worker
          image: snell-worker:latest
          args: ["--coordinator", "snell-coordinator:50051", "--threads", "2", "--grace-s", "20"]
          resources:
            requests: {cpu: "2", memory: 1Gi}
            limits: {cpu: "2", memory: 4Gi}
