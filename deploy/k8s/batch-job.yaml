# moodflow batch as a Kubernetes Indexed Job: one pod per chunk of takes, each running `moodflow batch` on its chunk
# (--chunk INDEX/CHUNKS), with the takes and the output folder on one shared volume. The rules of a local batch hold:
# a take done is skipped, each take is locked while a pod runs it (flock on the shared volume), DIR/batch.csv says
# where every take stands. Written against the Kubernetes Job API (batch/v1, completionMode: Indexed); no Kubernetes
# runs in moodflow's tests, but tests/batch/batch_test.sh parses this file and runs the pods' command below for every
# index (with /data moved to a temporary folder), checking that the planned batch ends with every take done.
#
# Before applying:
#   1. Plan the batch once, from a machine (or a pod) that sees the shared volume at the same path:
#        moodflow batch graphs/batch_track.toml --inputs '/data/takes/*.mp4' --out /data/annotated \
#          --arg performer=/data/performer --plan
#      This checks every take's graph and writes /data/annotated/.batch/takes.csv, the list every pod reads.
#   2. Set CHUNKS (below, twice) and `completions` to the same number: at most the number of takes; a pod's chunk is
#      every CHUNKS-th take from its index. `parallelism` is how many pods run at once.
#   3. Build an image with moodflow installed (scripts/install-deps.sh + the release build) and set `image`.
# A rerun of the same Job (delete and apply again) runs only what is not done; `--retry` in args runs failed takes too.
# A pod exits 1 when a take of its chunk failed (named in batch.csv), and its index counts as failed. A pod that dies
# (its node lost, OOM-killed) is retried for its index alone (backoffLimitPerIndex, Kubernetes >= 1.29): the retry
# skips the takes that pod had finished and runs the ones it lost. A retry does not run a failed take again (that
# needs --retry): a take that fails fails the same way each time.
apiVersion: batch/v1
kind: Job
metadata:
  name: moodflow-batch
spec:
  completionMode: Indexed
  completions: 8          # = CHUNKS
  parallelism: 4
  backoffLimitPerIndex: 2
  maxFailedIndexes: 8
  template:
    spec:
      restartPolicy: Never
      # A pod stopped (eviction, scale-down, kubectl delete) gets SIGTERM: moodflow batch stops its running takes,
      # which close their outputs, records them as interrupted and writes the summary; the grace period covers that.
      terminationGracePeriodSeconds: 60
      containers:
        - name: moodflow
          image: registry.example.org/moodflow:latest
          workingDir: /opt/moodflow
          command: ["sh", "-c"]
          args:
            - >-
              exec moodflow batch graphs/batch_track.toml
              --inputs /data/annotated/.batch/takes.csv --out /data/annotated
              --arg performer=/data/performer
              --jobs 1 --chunk "${JOB_COMPLETION_INDEX}/8"
          resources:
            requests: {cpu: "2", memory: 2Gi}
            limits: {cpu: "2", memory: 4Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: moodflow-data   # ReadWriteMany (NFS, CephFS, ...): every pod writes its takes there
