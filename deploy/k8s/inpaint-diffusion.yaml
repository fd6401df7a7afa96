# The diffusion inpainters: one Deployment per backend, one pod per GPU, one worker process per
# pod (the model loads once per process), each serving its own queue inpaint.<backend>.
# Replicas 0: scale up the backends whose weights lie in the weights volume
# (g4splat-weights, <backend>/ folders, `g4splat weights check` validates one), e.g.
#   kubectl -n g4splat scale deployment/inpaint-see3d --replicas=1
# A worker that cannot load its backend fails at start with the check's message.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: inpaint-see3d
  labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-see3d}
spec:
  replicas: 0
  selector:
    matchLabels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-see3d}
  template:
    metadata:
      labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-see3d}
    spec:
      securityContext: {runAsUser: 1000, fsGroup: 1000}
      terminationGracePeriodSeconds: 120
      containers:
        - name: worker
          image: g4splat-inpainter:latest
          command: [g4splat, worker, inpaint, --pool, prefork, --concurrency, "1"]
          env:
            - {name: G4SPLAT_INPAINT_BACKENDS, value: see3d}
            - {name: G4SPLAT_INPAINT_DEVICE, value: cuda}
          envFrom:
            - configMapRef: {name: g4splat-config}
          resources:
            requests: {cpu: "2", memory: 16Gi}
            limits: {memory: 32Gi, nvidia.com/gpu: 1}
          volumeMounts:
            - {name: store, mountPath: /data}
            - {name: weights, mountPath: /data/weights, readOnly: true}
      volumes:
        - name: store
          persistentVolumeClaim: {claimName: g4splat-store}
        - name: weights
          persistentVolumeClaim: {claimName: g4splat-weights, readOnly: true}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: inpaint-seva
  labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-seva}
spec:
  replicas: 0
  selector:
    matchLabels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-seva}
  template:
    metadata:
      labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-seva}
    spec:
      securityContext: {runAsUser: 1000, fsGroup: 1000}
      terminationGracePeriodSeconds: 120
      containers:
        - name: worker
          image: g4splat-inpainter:latest
          command: [g4splat, worker, inpaint, --pool, prefork, --concurrency, "1"]
          env:
            - {name: G4SPLAT_INPAINT_BACKENDS, value: seva}
            - {name: G4SPLAT_INPAINT_DEVICE, value: cuda}
          envFrom:
            - configMapRef: {name: g4splat-config}
          resources:
            requests: {cpu: "2", memory: 16Gi}
            limits: {memory: 32Gi, nvidia.com/gpu: 1}
          volumeMounts:
            - {name: store, mountPath: /data}
            - {name: weights, mountPath: /data/weights, readOnly: true}
      volumes:
        - name: store
          persistentVolumeClaim: {claimName: g4splat-store}
        - name: weights
          persistentVolumeClaim: {claimName: g4splat-weights, readOnly: true}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: inpaint-viewcrafter
  labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-viewcrafter}
spec:
  replicas: 0
  selector:
    matchLabels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-viewcrafter}
  template:
    metadata:
      labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-viewcrafter}
    spec:
      securityContext: {runAsUser: 1000, fsGroup: 1000}
      terminationGracePeriodSeconds: 120
      containers:
        - name: worker
          image: g4splat-inpainter:latest
          command: [g4splat, worker, inpaint, --pool, prefork, --concurrency, "1"]
          env:
            - {name: G4SPLAT_INPAINT_BACKENDS, value: viewcrafter}
            - {name: G4SPLAT_INPAINT_DEVICE, value: cuda}
          envFrom:
            - configMapRef: {name: g4splat-config}
          resources:
            requests: {cpu: "2", memory: 16Gi}
            limits: {memory: 32Gi, nvidia.com/gpu: 1}
          volumeMounts:
            - {name: store, mountPath: /data}
            - {name: weights, mountPath: /data/weights, readOnly: true}
      volumes:
        - name: store
          persistentVolumeClaim: {claimName: g4splat-store}
        - name: weights
          persistentVolumeClaim: {claimName: g4splat-weights, readOnly: true}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: inpaint-diffusers
  labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-diffusers}
spec:
  replicas: 0
  selector:
    matchLabels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-diffusers}
  template:
    metadata:
      labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: inpaint-diffusers}
    spec:
      securityContext: {runAsUser: 1000, fsGroup: 1000}
      terminationGracePeriodSeconds: 120
      containers:
        - name: worker
          image: g4splat-inpainter:latest
          command: [g4splat, worker, inpaint, --pool, prefork, --concurrency, "1"]
          env:
            - {name: G4SPLAT_INPAINT_BACKENDS, value: diffusers}
            - {name: G4SPLAT_INPAINT_DEVICE, value: cuda}
          envFrom:
            - configMapRef: {name: g4splat-config}
          resources:
            requests: {cpu: "2", memory: 16Gi}
            limits: {memory: 32Gi, nvidia.com/gpu: 1}
          volumeMounts:
            - {name: store, mountPath: /data}
            - {name: weights, mountPath: /data/weights, readOnly: true}
      volumes:
        - name: store
          persistentVolumeClaim: {claimName: g4splat-store}
        - name: weights
          persistentVolumeClaim: {claimName: g4splat-weights, readOnly: true}
