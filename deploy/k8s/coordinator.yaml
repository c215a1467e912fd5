# Snell coordinators: FastAPI + the TileQueue gRPC server, stateless (all state
# in Redis), so any number of replicas serve the same jobs.
# Image: docker build -f deploy/Dockerfile --target coordinator -t snell-coordinator .
# Secrets (deploy/secrets.sh makes them): snell-redis (the Redis password) and
# snell-coordinator (tokens.json: the hashes of the API and worker tokens).
# Only the HTTP port is published (Service snell-http). The gRPC port has a
# ClusterIP Service for the workers in the cluster, and network-policy.yaml
# lets only workers reach it. Validated offline by tests/deploy/; not run on a
# cluster here (no container engine on the machines this was written on).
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
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001}
      containers:
        - name: coordinator
          image: snell-coordinator:latest
          env:
            - name: REDIS_PASSWORD
              valueFrom: {secretKeyRef: {name: snell-redis, key: password}}
            # $(REDIS_PASSWORD) is expanded by Kubernetes; the password is hex, so URL-safe.
            - {name: SNELL_REDIS_URL, value: "redis://:$(REDIS_PASSWORD)@snell-redis:6379/0"}
            - name: SNELL_TOKENS
              valueFrom: {secretKeyRef: {name: snell-coordinator, key: tokens.json}}
            - {name: SNELL_HTTP_HOST, value: "0.0.0.0"}
            - {name: SNELL_HTTP_PORT, value: "8080"}
            - {name: SNELL_GRPC_HOST, value: "0.0.0.0"}
            - {name: SNELL_GRPC_PORT, value: "50051"}
          ports:
            - {name: http, containerPort: 8080}
            - {name: grpc, containerPort: 50051}
          # /healthz answers 503 while Redis is unreachable: readiness takes the
          # pod out of the Service at once; liveness waits two minutes, because
          # restarting a coordinator does not bring Redis back.
          readinessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 20
            failureThreshold: 6
          resources:
            requests: {cpu: 500m, memory: 512Mi}
            limits: {cpu: "2", memory: 2Gi}
          volumeMounts:
            - {name: tmp, mountPath: /tmp}  # uploads spool here
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
      volumes:
        - name: tmp
          emptyDir: {sizeLimit: 1Gi}
---
# The one published port: the HTTP API and the viewer. Put TLS in front of it
# (an Ingress or a load balancer with a certificate), or give the coordinator
# SNELL_TLS_CERT_FILE and SNELL_TLS_KEY_FILE.
apiVersion: v1
kind: Service
metadata:
  name: snell-http
  labels: {app: snell, component: coordinator}
spec:
  type: LoadBalancer
  selector: {app: snell, component: coordinator}
  ports:
    - {name: http, port: 8080, targetPort: http}
---
# The workers' way in, inside the cluster only. A worker's gRPC connection is
# long-lived and stays on the coordinator it reached; any coordinator serves
# any lease, and a worker whose coordinator goes away reconnects to another.
apiVersion: v1
kind: Service
metadata:
  name: snell-grpc
  labels: {app: snell, component: coordinator}
spec:
  type: ClusterIP
  selector: {app: snell, component: coordinator}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
