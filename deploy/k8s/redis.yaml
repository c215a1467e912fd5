# Redis: all of Snell's state (queue, leases, jobs, tile sums, scenes, blobs).
# One replica on a persistent volume. The append-only file is fsynced every
# second (appendfsync everysec): a crash of the Redis process or its node loses
# at most the last second of writes, and a graceful restart loses nothing
# (Redis fsyncs the AOF on SIGTERM). What such a loss costs Snell: a tile
# committed in that second is rendered again (its lease is still pending after
# the restart and is reclaimed); a job accepted in that second may be gone.
# The password comes from the Secret snell-redis (deploy/secrets.sh makes it).
# It is the default user's (requirepass), not an ACL user's with the default
# user turned off: Redis 7 replays the AOF's transactions as the default user
# and silently drops those it may not run (redis/redis#14541), and every tile
# commit is a transaction (tests/deploy/ shows both).
# Validated offline against the Kubernetes schemas by tests/deploy/; not run on
# a cluster here (no container engine on the machines this was written on).
apiVersion: v1
kind: Service
metadata:
  name: snell-redis
  labels: {app: snell, component: redis}
spec:
  clusterIP: None  # headless: the StatefulSet's governing Service; never published
  selector: {app: snell, component: redis}
  ports:
    - {name: redis, port: 6379, targetPort: redis}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: snell-redis
  labels: {app: snell, component: redis}
spec:
  serviceName: snell-redis
  replicas: 1
  selector:
    matchLabels: {app: snell, component: redis}
  template:
    metadata:
      labels: {app: snell, component: redis}
    spec:
      # The image's redis user; fsGroup makes the volume writable by it.
      securityContext: {runAsNonRoot: true, runAsUser: 999, runAsGroup: 999, fsGroup: 999}
      # Time to write the AOF's last second on shutdown.
      terminationGracePeriodSeconds: 30
      containers:
        - name: redis
          image: redis:7.0
          env:
            - name: REDIS_PASSWORD
              valueFrom: {secretKeyRef: {name: snell-redis, key: password}}
            - name: REDISCLI_AUTH  # redis-cli in the probes authenticates with it
              valueFrom: {secretKeyRef: {name: snell-redis, key: password}}
          # maxmemory stays below the memory limit, with noeviction: when full,
          # Redis refuses writes (the coordinator answers 503) instead of
          # evicting jobs or being OOM-killed.
          args:
            - redis-server
            - --appendonly
            - "yes"
            - --appendfsync
            - everysec
            - --save
            - ""
            - --dir
            - /data
            - --maxmemory
            - 3gb
            - --maxmemory-policy
            - noeviction
            - --requirepass
            - $(REDIS_PASSWORD)
          ports:
            - {name: redis, containerPort: 6379}
          volumeMounts:
            - {name: data, mountPath: /data}
          # redis-cli exits 0 on an error reply (NOAUTH, LOADING), so look for PONG.
          readinessProbe:
            exec: {command: [sh, -c, "redis-cli ping | grep -q PONG"]}
            periodSeconds: 5
          livenessProbe:
            exec: {command: [sh, -c, "redis-cli ping | grep -q PONG"]}
            initialDelaySeconds: 30  # loading a large AOF answers LOADING for a while
            periodSeconds: 20
            failureThreshold: 6
          resources:
            requests: {cpu: "1", memory: 4Gi}
            limits: {cpu: "2", memory: 4Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests: {storage: 20Gi}
