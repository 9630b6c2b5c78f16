# Merge into the ingress-nginx controller's ConfigMap: the hash key of a request is the
# session or job id in its path (anything else hashes on the request id, i.e. spreads).
# The regex is quoted: unquoted, nginx reads the `{` of `{32}` as a block and rejects the
# whole configuration (tests/ingress_hash.rs found it).
apiVersion: v1
kind: ConfigMap
metadata:
  name: ingress-nginx-controller
  namespace: ingress-nginx
data:
  http-snippet: |
    map $uri $shapeshift_key {
      "~^/v1/(sessions|jobs)/(?<sid>[0-9a-f]{32})" $sid;
      default $request_id;
    }
