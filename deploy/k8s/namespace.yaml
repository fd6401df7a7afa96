apiVersion: v1
kind: Namespace
metadata:
  name: g4splat
