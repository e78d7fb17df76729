# Kubernetes Indexed Job: one pod per shard of a session's fit (deploy/README.md), after the
# detection pass (detect-indexed-job.yaml; without it every shard runs the detector over the
# whole session itself):
#   kubectl apply -f deploy/kubernetes/fit-indexed-job.yaml
#   kubectl wait --for=condition=complete --timeout=6h job/aircap-fit-shards
#   kubectl apply -f deploy/kubernetes/merge-job.yaml
# Shard K = JOB_COMPLETION_INDEX + 1 of N = .spec.completions (keep AIRCAP_SHARDS equal to it).
# The session and the outputs live on a ReadWriteMany volume (claim `aircap-data`): the
# session under /data/sessions/<name>, the outputs under /data/fits/<name>.
# The image holds aircap-gs, the repository's deploy/ folder at /opt/aircap/deploy, the
# prepared models (AIRCAP_MODELS_DIR) and ONNX Runtime (ORT_DYLIB_PATH).
apiVersion: batch/v1
kind: Job
metadata:
  name: aircap-fit-shards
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
        - name: fit
          image: registry.example.org/aircap/aircap-gs:latest
          command: ["/bin/bash", "-c"]
          args:
            - exec /opt/aircap/deploy/fit-shard.sh "$((JOB_COMPLETION_INDEX + 1))" "$AIRCAP_SHARDS" "$AIRCAP_SESSION" "$AIRCAP_OUT"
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
