# Who may talk to whom (enforced where the cluster's network plugin supports
# NetworkPolicy): Redis only from coordinators, the coordinators' gRPC port
# only from workers, their HTTP port from anywhere, workers from nobody.
# Validated offline by tests/deploy/.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: snell-redis
  labels: {app: snell, component: redis}
spec:
  podSelector:
    matchLabels: {app: snell, component: redis}
  policyTypes: [Ingress]
  ingress:
    - from:
        - podSelector:
            matchLabels: {app: snell, component: coordinator}
      ports:
        - {protocol: TCP, port: 6379}
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: snell-coordinator
  labels: {app: snell, component: coordinator}
spec:
  podSelector:
    matchLabels: {app: snell, component: coordinator}
  policyTypes: [Ingress]
  ingress:
    - ports:  # the HTTP API and viewer, from anywhere (bearer tokens guard it)
        - {protocol: TCP, port: 8080}
    - from:
        - podSelector:
            matchLabels: {app: snell, component: worker}
      ports:
        - {protocol: TCP, port: 50051}
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: snell-worker
  labels: {app: snell, component: worker}
spec:
  podSelector:
    matchLabels: {app: snell, component: worker}
  policyTypes: [Ingress]
  ingress: []  # workers only call out
