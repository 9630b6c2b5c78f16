apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: shapeshift
  labels: {app.kubernetes.io/name: shapeshift}
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: shapeshift}
  minReplicas: 2
  maxReplicas: 8
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
  behavior:
    scaleDown:
      # Scaling down moves sessions' caches: do it slowly.
      stabilizationWindowSeconds: 600
