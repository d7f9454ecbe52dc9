# A campaign as a Kubernetes Indexed Job: pod k plays shard k of N
# (`marineblue campaign` reads JOB_COMPLETION_INDEX, and the count from
# CAMPAIGN_SHARDS, which must equal `completions`). Results go to a shared
# volume; merge them with `marineblue campaign report /results/nightly`
# from any pod or machine that mounts it.
#
#   docker build -f tools/k8s/Dockerfile -t registry.example/marineblue:latest . && docker push …
#   kubectl apply -f tools/k8s/campaign-job.yaml
#   kubectl wait --for=condition=complete job/marineblue-nightly --timeout=6h
apiVersion: batch/v1
kind: Job
metadata:
  name: marineblue-nightly
spec:
  completionMode: Indexed
  completions: 10          # N shards
  parallelism: 10
  backoffLimitPerIndex: 2  # a re-run pod skips the games its shard already recorded
  maxFailedIndexes: 10
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: campaign
          image: registry.example/marineblue:latest
          args: ["campaign", "campaigns/nightly.toml", "--out", "/results/nightly"]
          env:
            - name: CAMPAIGN_SHARDS
              value: "10"   # = completions
          resources:
            requests: { cpu: "2", memory: 4Gi }
            limits: { cpu: "2", memory: 4Gi }
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: marineblue-results   # ReadWriteMany (NFS, CephFS, …)
