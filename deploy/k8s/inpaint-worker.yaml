# One pod per GPU, one worker process per pod: the model is loaded once per process.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: inpaint-worker
  labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-worker}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-worker}
  template:
    metadata:
      labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-worker}
    spec:
      securityContext: {runAsUser: 1000, fsGroup: 1000}
      terminationGracePeriodSeconds: 120
      containers:
        - name: worker
          image: g4splat-inpainter:latest
          command: [g4splat, worker, inpaint, --pool, prefork, --concurrency, "1"]
          env:
            - {name: G4SPLAT_INPAINT_DEVICE, value: cuda}
          envFrom:
            - configMapRef: {name: g4splat-config}
          resources:
            requests: {cpu: "2", memory: 16Gi}
            limits: {memory: 32Gi, nvidia.com/gpu: 1}
          volumeMounts: [{name: store, mountPath: /data}]
      volumes:
        - name: store
          persistentVolumeClaim: {claimName: g4splat-store}
