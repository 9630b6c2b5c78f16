apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: shapeshift
  labels: {app.kubernetes.io/name: shapeshift}
spec:
  minAvailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: shapeshift}
