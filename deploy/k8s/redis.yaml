# Redis for Snell: all of the service's state (queue, jobs, tile accumulators).
# NOT TESTED here (no cluster or Docker engine on the machine this was written on).
# One replica without persistence: a restart loses the jobs in it; add a
# PersistentVolumeClaim and --appendonly yes to keep them.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: snell-redis
  labels: {app: snell, component: redis}
spec:
  replicas: 1
  selector:
    matchLabels: {app: snell, component: redis}
  template:
    metadata:
      labels: {app: snell, component: redis}
    spec:
      containers:
        - name: redis
          image: redis:7.0
          args: ["redis-server", "--save", "", "--appendonly", "no"]
          ports:
            - containerPort: 6379
          readinessProbe:
            exec: {command: ["redis-cli", "ping"]}
            periodSeconds: 5
          resources:
            requests: {cpu: 250m, memory: 512Mi}
---
apiVersion: v1
kind: Service
metadata:
  name: snell-redis
  labels: {app: snell, component: redis}
spec:
  selector: {app: snell, component: redis}
  ports:
    - name: redis
      port: 6379
