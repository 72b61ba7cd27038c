# Configuration for generating a Python client from openapi.json with openapi-python-client:
#   openapi-python-client generate --path openapi/openapi.json \
#       --config openapi/openapi-python-client.yaml --output-path my_ers_client --meta none
# The generator reads only JSON, text and octet-stream bodies by default: the PNG heatmap
# (image/png) is read as binary (a File with the PNG bytes) and error bodies
# (application/problem+json, RFC 9457) as JSON. No formatter is run after
# generating (its default runs ruff, which may not be installed).
content_type_overrides:
  image/png: application/octet-stream
  application/problem+json: application/json
post_hooks: []
