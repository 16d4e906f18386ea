# quaygrasp on Kubernetes: one pod per crane group, HTTP :8080 and gRPC :50051.
# The image is built from this repository (scripts/serve.sh shows the run-time
# needs: the binary, model/quaydepth.onnx and libonnxruntime.so via ORT_DYLIB_PATH).
# A new model without a restart: mount the model directory from a volume, rename
# the new quaydepth.onnx and calibration.json over the old ones, then
# send the server SIGHUP, e.g. `kubectl exec POD -- kill -HUP 1` in an image with
# a shell, the binary being PID 1.
apiVersion: v1
kind: ConfigMap
metadata:
  name: quaygrasp
  labels: {app.kubernetes.io/name: quaygrasp}
data:
  quaygrasp.toml: |
    http_addr = "0.0.0.0:8080"
    grpc_addr = "0.0.0.0:50051"
    model = "/opt/quaygrasp/model/quaydepth.onnx"
    # Absolute: the default (model/calibration.json) is relative to the working
    # directory, and without it grasps carry the planner's raw scores.
    calibration = "/opt/quaygrasp/model/calibration.json"
    max_batch_size = 1
    max_queue_delay_ms = 0
    max_queue_size = 64
    default_timeout_ms = 2000
    max_timeout_ms = 10000
    intra_op_threads = 1
    instances = 2
    provider = "cpu"
    drain_timeout_s = 20
    log_json = true
    # Unit loads known by their footprint: a load of one's footprint standing two or
    # three of its units tall is gripped within its top unit when a request gives no
    # unit_height_m. List the bagged units this quay handles; `unit_loads = []` (before
    # any table) turns the catalogue off. This entry is the default.
    [[unit_loads]]
    name = "sack_50kg"
    short_side_m = [0.60, 0.65]
    long_side_m = [0.95, 1.10]
    unit_height_m = [0.15, 0.25]
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: quaygrasp
  labels: {app.kubernetes.io/name: quaygrasp}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: quaygrasp}
  strategy:
    type: RollingUpdate
    rollingUpdate: {maxUnavailable: 0, maxSurge: 1}
  template:
    metadata:
      labels: {app.kubernetes.io/name: quaygrasp}
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      # Longer than drain_timeout_s: the drain, not the kubelet, ends the pod.
      terminationGracePeriodSeconds: 30
      containers:
        - name: quaygrasp
          image: quaygrasp:0.1.0
          args: ["serve", "--config", "/etc/quaygrasp/quaygrasp.toml"]
          env:
            - {name: ORT_DYLIB_PATH, value: /opt/quaygrasp/lib/libonnxruntime.so}
            - {name: RUST_LOG, value: info}
          ports:
            - {name: http, containerPort: 8080}
            - {name: grpc, containerPort: 50051}
          resources:
            requests: {cpu: "2", memory: 512Mi}
            limits: {cpu: "2", memory: 1Gi}
          startupProbe:
            httpGet: {path: /health/ready, port: http}
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            grpc: {port: 50051, service: quaygrasp.v1.GraspPlanner}
            periodSeconds: 2
            failureThreshold: 1
          livenessProbe:
            httpGet: {path: /health/live, port: http}
            periodSeconds: 10
            failureThreshold: 3
          volumeMounts:
            - {name: config, mountPath: /etc/quaygrasp, readOnly: true}
          securityContext:
            runAsNonRoot: true
            runAsUser: 10001
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
      volumes:
        - name: config
          configMap: {name: quaygrasp}
---
apiVersion: v1
kind: Service
metadata:
  name: quaygrasp
  labels: {app.kubernetes.io/name: quaygrasp}
spec:
  selector: {app.kubernetes.io/name: quaygrasp}
  ports:
    - {name: http, port: 8080, targetPort: http}
    - {name: grpc, port: 50051, targetPort: grpc, appProtocol: grpc}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: quaygrasp
spec:
  minAvailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: quaygrasp}
