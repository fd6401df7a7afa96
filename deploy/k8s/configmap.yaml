# Settings shared by every role (G4SPLAT_* as in g4splat.core.settings).
apiVersion: v1
kind: ConfigMap
metadata:
  name: g4splat-config
data:
  G4SPLAT_ARTIFACT_ROOT: /data/store
  G4SPLAT_REDIS_URL: redis://redis:6379/0
  G4SPLAT_WEIGHTS_DIR: /data/weights
  G4SPLAT_INPAINT_TRANSPORT: queue
  G4SPLAT_INPAINT_BACKENDS: opencv
  # Above the longest job: Redis re-delivers unacknowledged messages after it.
  G4SPLAT_VISIBILITY_TIMEOUT_S: "43200"
  G4SPLAT_LEASE_TTL_S: "120"
  G4SPLAT_MAX_ATTEMPTS: "3"
  G4SPLAT_RECONCILE_INTERVAL_S: "30"
  HF_HUB_OFFLINE: "1"
