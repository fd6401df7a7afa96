# Not part of the kustomization: create the real one with
#   kubectl -n g4splat create secret generic g4splat-secrets \
#     --from-literal=G4SPLAT_API_KEYS="alice:$(printf %s "$KEY" | sha256sum | cut -d' ' -f1)"
apiVersion: v1
kind: Secret
metadata:
  name: g4splat-secrets
type: Opaque
stringData:
  G4SPLAT_API_KEYS: "owner:<sha256 hex of the bearer key>"
