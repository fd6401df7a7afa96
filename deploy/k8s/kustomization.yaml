# kubectl apply -k deploy/k8s   (after creating the Secret from secret.example.yaml)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: g4splat
resources:
  - namespace.yaml
  - configmap.yaml
  - store-pvc.yaml
  - redis.yaml
  - api.yaml
  - reconstruct-worker.yaml
  - inpaint-worker.yaml
  - inpaint-diffusion.yaml
