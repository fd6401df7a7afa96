apiVersion: apps/v1
kind: Deployment
metadata:
  name: api
  labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: api}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: api}
  template:
    metadata:
      labels: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: api}
    spec:
      securityContext: {runAsUser: 1000, fsGroup: 1000}
      containers:
        - name: api
          image: g4splat-reconstructor:latest
          command: [g4splat, serve]
          env:
            - {name: G4SPLAT_HOST, value: 0.0.0.0}
            - {name: G4SPLAT_PORT, value: "8000"}
          envFrom:
            - configMapRef: {name: g4splat-config}
            - secretRef: {name: g4splat-secrets}
          ports: [{containerPort: 8000, name: http}]
          readinessProbe:
            tcpSocket: {port: http}
            periodSeconds: 5
          resources:
            requests: {cpu: 250m, memory: 512Mi}
            limits: {memory: 2Gi}
          volumeMounts: [{name: store, mountPath: /data}]
      volumes:
        - name: store
          persistentVolumeClaim: {claimName: g4splat-store}
---
apiVersion: v1
kind: Service
metadata:
  name: api
spec:
  selector: {app.kubernetes.io/name: g4splat, app.kubernetes.io/component: api}
  ports: [{port: 80, targetPort: http}]
