# A survey as a Kubernetes Indexed Job: pod I of N measures the manifest rows with
# row % N == I into one shared volume (Hive partition shard=I). Resubmitted pods resume from
# their last complete chunk. When the job has completed:
#   kubectl exec … -- binast verify --data /data/tables --manifest /data/survey/manifest.csv
# The image needs binast on its PATH; the volume holds the manifest, the images it names and
# the output folder.
# To write to a bucket instead (the volume then needs only the manifest and images, and may be
# ReadOnlyMany): `--out s3://bucket/tables`, the AWS variables from a Secret
# (`envFrom: [{secretRef: {name: binast-s3}}]`), and `kubectl exec … -- binast verify --data
# s3://bucket/tables --manifest …`; each pod stages its shard in its own temporary folder.
apiVersion: batch/v1
kind: Job
metadata:
  name: binast-measure
spec:
  completionMode: Indexed
  completions: 16   # N: the shard count; every pod must use the same N
  parallelism: 16
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: measure
          image: binast:latest
          env:
            - name: SHARDS
              value: "16"   # = completions
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec binast measure --manifest /data/survey/manifest.csv
              --out /data/tables --shard "$JOB_COMPLETION_INDEX/$SHARDS"
              --threads 2 --resume
          resources:
            requests: {cpu: "2", memory: 2Gi}
            limits: {memory: 2Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: binast-data   # ReadWriteMany (NFS, CephFS, EFS …)
