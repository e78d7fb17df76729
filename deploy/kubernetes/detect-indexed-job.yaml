# Kubernetes Indexed Job: the detection pass of a cluster fit, one pod per shard (deploy/README.md).
#   kubectl apply -f deploy/kubernetes/detect-indexed-job.yaml
#   kubectl wait --for=condition=complete --timeout=6h job/aircap-fit-detect
#   kubectl apply -f deploy/kubernetes/fit-indexed-job.yaml   (then the merge)
# Shard K = JOB_COMPLETION_INDEX + 1 of N = .spec.completions (keep AIRCAP_SHARDS equal to it).
# Same volume, image and paths as fit-indexed-job.yaml.
apiVersion: batch/v1
kind: Job
metadata:
  name: aircap-fit-detect
  labels:
    app.kubernetes.io/name: aircap-fit
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  # A shard is retried on its own; the merge needs every one.
  backoffLimitPerIndex: 2
  maxFailedIndexes: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: aircap-fit
    spec:
      restartPolicy: Never
      containers:
        - name: detect
          image: registry.example.org/aircap/aircap-gs:latest
          command: ["/bin/bash", "-c"]
          args:
            - exec /opt/aircap/deploy/detect-shard.sh "$((JOB_COMPLETION_INDEX + 1))" "$AIRCAP_SHARDS" "$AIRCAP_SESSION" "$AIRCAP_OUT"
          env:
            - name: AIRCAP_SHARDS
              value: "8"
            - name: AIRCAP_SESSION
              value: /data/sessions/demo
            - name: AIRCAP_OUT
              value: /data/fits/demo
            - name: AIRCAP_MODELS_DIR
              value: /opt/aircap/models
            - name: ORT_DYLIB_PATH
              value: /opt/aircap/models/onnxruntime/libonnxruntime.so.1.32.0
            - name: RAYON_NUM_THREADS
              value: "4"
          resources:
            requests:
              cpu: "4"
              memory: 8Gi
            limits:
              memory: 8Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: aircap-data
