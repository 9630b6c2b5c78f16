# ingress-nginx: requests of one session (or job) go to one replica by consistent
# hashing on the id in the path, so its prepared session stays warm in that replica's
# cache; the variable is defined by the controller snippet in ingress-nginx-config.yaml.
apiVersion: networking.k8s.io/v1
kind: Ingress
metadata:
  name: shapeshift
  labels: {app.kubernetes.io/name: shapeshift}
  annotations:
    nginx.ingress.kubernetes.io/upstream-hash-by: "$shapeshift_key"
    nginx.ingress.kubernetes.io/proxy-body-size: "256m"
    nginx.ingress.kubernetes.io/proxy-buffering: "off"
    nginx.ingress.kubernetes.io/proxy-request-buffering: "off"
    nginx.ingress.kubernetes.io/proxy-read-timeout: "600"
spec:
  ingressClassName: nginx
  rules:
    - host: shapeshift.example.com
      http:
        paths:
          - path: /
            pathType: Prefix
            backend:
              service:
                name: shapeshift
                port: {name: http}
