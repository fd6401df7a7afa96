apiVersion: apps/v1
kind: Deployment
metadata:
  name: reconstruct-worker
  labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: reconstruct-worker}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: reconstruct-worker}
  template:
    metadata:
      labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: reconstruct-worker}
    spec:
      securityContext: {runAsUser: 1000, fsGroup: 1000}
      # TERM makes Celery finish the running job; a job cut after this is resumed elsewhere.
      terminationGracePeriodSeconds: 300
      containers:
        - name: worker
          image: g4splat-reconstructor:latest
          command: [g4splat, worker, reconstruct, --pool, prefork, --concurrency, "1"]
          envFrom:
            - configMapRef: {name: g4splat-config}
          resources:
            requests: {cpu: "4", memory: 8Gi}
            limits: {memory: 24Gi}
          volumeMounts: [{name: store, mountPath: /data}]
      volumes:
        - name: store
          persistentVolumeClaim: {claimName: g4splat-store}
