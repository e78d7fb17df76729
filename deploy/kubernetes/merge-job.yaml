# Kubernetes Job: merge the shards' parts (after job/aircap-fit-shards completed).
#   kubectl apply -f deploy/kubernetes/merge-job.yaml
apiVersion: batch/v1
kind: Job
metadata:
  name: aircap-fit-merge
  labels:
    app.kubernetes.io/name: aircap-fit
spec:
  backoffLimit: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: aircap-fit
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.org/aircap/aircap-gs:latest
          command: ["/bin/bash", "-c"]
          args:
            - exec /opt/aircap/deploy/merge.sh "$AIRCAP_SESSION" "$AIRCAP_OUT"
          env:
            - name: AIRCAP_SESSION
              value: /data/sessions/demo
            - name: AIRCAP_OUT
              value: /data/fits/demo
            - name: AIRCAP_MODELS_DIR
              value: /opt/aircap/models
            - name: ORT_DYLIB_PATH
              value: /opt/aircap/models/onnxruntime/libonnxruntime.so.1.32.0
          resources:
            requests:
              cpu: "2"
              memory: 8Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: aircap-data
