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
  SHAPESHIFT_CORS_ORIGIN: "https://tools.example.com"
  RUST_LOG: "info"
