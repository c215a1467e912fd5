# Snell coordinators: FastAPI + the TileQueue gRPC server, stateless (all state
# in Redis), so any number of replicas serve the same jobs.
# NOT TESTED here (no cluster or Docker engine on the machine this was written on).
# Image: docker build -f deploy/Dockerfile --target coordinator -t snell-coordinator .
apiVersion: apps/v1
kind: Deployment
metadata:
  name: snell-coordinator
  labels: {app: snell, component: coordinator}
spec:
  replicas: 2
  selector:
    matchLabels: {app: snell, component: coordinator}
  template:
    metadata:
      labels: {app: snell, component: coordinator}
    spec:
      containers:
        - name: coordinator
          image: snell-coordinator:latest
          env:
            - {name: SNELL_REDIS_URL, value: "redis://snell-redis:6379/0"}
            - {name: SNELL_HTTP_HOST, value: "0.0.0.0"}
            - {name: SNELL_GRPC_HOST, value: "0.0.0.0"}
          ports:
            - {name: http, containerPort: 8080}
            - {name: grpc, containerPort: 50051}
          readinessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 20
            failureThreshold: 6
          resources:
            requests: {cpu: 500m, memory: 512Mi}
---
# One Service for both ports. A worker's gRPC connection is long-lived, so it
# stays on the coordinator it first reached; that is fine, any coordinator
# serves any lease.
apiVersion: v1
kind: Service
metadata:
  name: snell-coordinator
  labels: {app: snell, component: coordinator}
spec:
  selector: {app: snell, component: coordinator}
  ports:
    - {name: http, port: 8080, targetPort: http}
    - {name: grpc, port: 50051, targetPort: grpc}
