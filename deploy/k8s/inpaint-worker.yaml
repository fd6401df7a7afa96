# The weight-free inpainter (OpenCV Telea) on the CPU; the diffusion backends run on GPUs
# (inpaint-diffusion.yaml). The reconstructor image holds the inpainter package.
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
          image: g4splat-reconstructor:latest
          command: [g4splat, worker, inpaint, --pool, prefork, --concurrency, "1"]
          env:
            - {name: G4SPLAT_INPAINT_BACKENDS, value: opencv}
          envFrom:
            - configMapRef: {name: g4splat-config}
          resources:
            requests: {cpu: "1", memory: 1Gi}
            limits: {memory: 4Gi}
          volumeMounts: [{name: store, mountPath: /data}]
      volumes:
        - name: store
          persistentVolumeClaim: {claimName: g4splat-store}
