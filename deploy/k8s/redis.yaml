# Broker and live events only; its append-only file makes restarts cheap, but losing it
# loses no job (the workers' reconciler re-enqueues from the job records).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: redis-data
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests:
      storage: 2Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: redis
  labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: redis}
spec:
  replicas: 1
  strategy: {type: Recreate}
  selector:
    matchLabels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: redis}
  template:
    metadata:
      labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: redis}
    spec:
      containers:
        - name: redis
          image: redis:7.2-alpine
          command: [redis-server, --appendonly, "yes", --appendfsync, everysec, --maxmemory-policy, noeviction]
          ports: [{containerPort: 6379, name: redis}]
          readinessProbe:
            exec: {command: [redis-cli, ping]}
            periodSeconds: 5
          resources:
            requests: {cpu: 100m, memory: 256Mi}
            limits: {memory: 1Gi}
          volumeMounts: [{name: data, mountPath: /data}]
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: redis-data}
---
apiVersion: v1
kind: Service
metadata:
  name: redis
spec:
  selector: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: redis}
  ports: [{port: 6379, targetPort: redis}]
