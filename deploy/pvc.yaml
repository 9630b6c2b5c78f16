# The store every replica shares: sessions (inputs, configurations) and jobs (queue,
# leases, outputs). Needs a ReadWriteMany class (NFS, CephFS, EFS, Filestore, …).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: shapeshift-store
  labels: {app.kubernetes.io/name: shapeshift}
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 100Gi
