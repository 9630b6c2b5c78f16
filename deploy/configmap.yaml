apiVersion: v1
kind: ConfigMap
metadata:
  name: shapeshift
  labels: {app.kubernetes.io/name: shapeshift}
data:
  SHAPESHIFT_ADDR: "0.0.0.0:8080"
  SHAPESHIFT_DATA_DIR: "/data"
  SHAPESHIFT_CACHE_MB: "1536"
  SHAPESHIFT_SESSION_TTL: "24h"
  SHAPESHIFT_MAX_UPLOAD_MB: "256"
  SHAPESHIFT_JOB_LEASE: "30s"
  # Below the pod's terminationGracePeriodSeconds (30): open streams are cut at it,
  # and a running job releases its lease at SIGTERM for another replica.
  SHAPESHIFT_SHUTDOWN_TIMEOUT: "20s"
  SHAPESHIFT_CORS_ORIGIN: "https://tools.example.com"
  RUST_LOG: "info"
