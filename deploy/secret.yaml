# Replace the token before applying (or create the Secret from your secret store).
apiVersion: v1
kind: Secret
metadata:
  name: shapeshift
  labels: {app.kubernetes.io/name: shapeshift}
type: Opaque
stringData:
  SHAPESHIFT_TOKEN: "change-me"
