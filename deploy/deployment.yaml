apiVersion: apps/v1
kind: Deployment
metadata:
  name: shapeshift
  labels: {app.kubernetes.io/name: shapeshift}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: shapeshift}
  strategy:
    type: RollingUpdate
    rollingUpdate: {maxUnavailable: 0, maxSurge: 1}
  template:
    metadata:
      labels: {app.kubernetes.io/name: shapeshift}
    spec:
      # More than SHAPESHIFT_SHUTDOWN_TIMEOUT (configmap.yaml): the server has cut its
      # open streams and released its job before the kubelet's SIGKILL.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: shapeshift
          image: registry.example.com/shapeshift:0.1.0
          args: ["serve", "--no-demo"]
          ports:
            - {name: http, containerPort: 8080}
          envFrom:
            - configMapRef: {name: shapeshift}
            - secretRef: {name: shapeshift}
          resources:
            requests: {cpu: "2", memory: 2Gi}
            limits: {memory: 3Gi}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
            failureThreshold: 3
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: store, mountPath: /data}
            - {name: tmp, mountPath: /tmp}
      volumes:
        - name: store
          persistentVolumeClaim: {claimName: shapeshift-store}
        - name: tmp
          emptyDir: {}
