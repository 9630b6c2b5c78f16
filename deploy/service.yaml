apiVersion: v1
kind: Service
metadata:
  name: shapeshift
  labels: {app.kubernetes.io/name: shapeshift}
spec:
  selector: {app.kubernetes.io/name: shapeshift}
  ports:
    - {name: http, port: 80, targetPort: http}
