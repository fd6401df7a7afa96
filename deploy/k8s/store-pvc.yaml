# The artifact store, shared by the API and both workers: needs ReadWriteMany and working
# flock (e.g. NFSv4, CephFS), because job records are updated under fcntl locks.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: g4splat-store
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 200Gi
---
# The diffusion models' weights, <backend>/ folders (read-only to the inpaint workers); filled
# by the operator, never downloaded by the service.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: g4splat-weights
spec:
  accessModes: [ReadOnlyMany]
  resources:
    requests:
      storage: 100Gi
