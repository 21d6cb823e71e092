# A Monte Carlo campaign as a Kubernetes Indexed Job: one shard per
# completion index, read from $JOB_COMPLETION_INDEX (--shard auto/K), with
# K = completions. The shards write to one ReadWriteMany volume; merge them
# when the Job has completed:
#
#   kubectl apply -f launch/campaign-k8s.yaml
#   kubectl wait --for=condition=complete job/atitude-mc --timeout=2h
#   kubectl run atitude-merge --rm -i --restart=Never --image=atitude:0.1.0 \
#     --overrides='{"spec":{"volumes":[{"name":"campaign","persistentVolumeClaim":{"claimName":"atitude-campaign"}}],"containers":[{"name":"m","image":"atitude:0.1.0","command":["atitude","mc","merge","/campaign"],"volumeMounts":[{"name":"campaign","mountPath":"/campaign"}]}]}}'
#
# The image holds the atitude binary and the launch/ folder (docs/campaigns.md).
apiVersion: batch/v1
kind: Job
metadata:
  name: atitude-mc
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 8
  backoffLimit: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: atitude:0.1.0
          workingDir: /opt/atitude
          command: ["atitude", "mc", "launch/nominal.toml", "--runs", "10000", "--duration", "6180",
                    "--shard", "auto/16", "--jobs", "2", "--out", "/campaign"]
          resources:
            requests: {cpu: "2", memory: 256Mi}
            limits: {memory: 512Mi}
          volumeMounts:
            - name: campaign
              mountPath: /campaign
      volumes:
        - name: campaign
          persistentVolumeClaim:
            claimName: atitude-campaign
