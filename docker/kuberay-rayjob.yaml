# A KubeRay RayJob: creates a Ray cluster, runs one training, and tears the cluster down. Self-contained:
# this file defines the run volume and TensorBoard too (the same objects as kuberay-raycluster.yaml, so
# applying both files is harmless), and does not need the RayCluster of that file.
#
# Needs: the KubeRay operator >= v1.5.1 (spec.rayClusterSpec.authOptions: Ray >= 2.52 turns token
# authentication on by default, and the operator then creates the cluster's token Secret and hands the
# token to the Ray containers and to the submitter pod) and a storage class with ReadWriteMany.
#
#   kubectl apply -f docker/kuberay-rayjob.yaml
#   kubectl logs -f job/climb-default         (the submitter pod follows the job's logs)
#   kubectl port-forward service/climb-tensorboard 6006:6006     (the curves, during and after the run)
#   the token, while the cluster exists (to reach its dashboard with a port-forward):
#     kubectl get secret "$(kubectl get rayjob climb-default -o jsonpath='{.status.rayClusterName}')" \
#         -o jsonpath='{.data.auth_token}' | base64 -d
#
# The job runs the image's installed package and shipped experiments (no working_dir upload); the run
# folder goes to /runs on the PVC, which outlives the cluster. Every node mounts /runs: the driver (on the
# head) writes there, and a transfer run's learner (on a worker) reads its source checkpoint from there.
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: climb-default
spec:
  # 14 rollout workers x 4 envs on the 16 worker CPUs (the learner takes one more); 1024 steps per env per batch
  entrypoint: >-
    climb train default --logdir /runs --no-progress
    --set workers.num_workers=14 --set train.steps_per_iteration=57344 --set train.total_steps=10000000
  shutdownAfterJobFinishes: true
  # Seconds the finished job's cluster (18 CPUs) is kept for a look at its dashboard and logs before it is
  # deleted; the run folder stays on the PVC. Small, so that the CPUs go back quickly.
  ttlSecondsAfterFinished: 60
  rayClusterSpec:
    rayVersion: "2.61.0"          # must match the image (constraints.txt pins ray)
    authOptions:
      mode: token
    headGroupSpec:
      rayStartParams: {num-cpus: "0", dashboard-host: "0.0.0.0"}
      template:
        spec:
          securityContext: &pod-security
            runAsUser: 1000
            runAsGroup: 1000
            runAsNonRoot: true
            fsGroup: 1000
            seccompProfile: {type: RuntimeDefault}
          containers:
            - name: ray-head
              image: climb-rl:0.2.0
              imagePullPolicy: IfNotPresent
              securityContext: &container-security
                allowPrivilegeEscalation: false
                capabilities: {drop: [ALL]}
              resources:
                requests: {cpu: "2", memory: 8Gi}
                limits: {cpu: "2", memory: 8Gi}
              volumeMounts:
                - {name: runs, mountPath: /runs}
                - {name: dshm, mountPath: /dev/shm}
          volumes:
            - name: runs
              persistentVolumeClaim: {claimName: climb-runs}
            - name: dshm
              emptyDir: {medium: Memory, sizeLimit: 2Gi}
    workerGroupSpecs:
      - groupName: cpu
        replicas: 2
        minReplicas: 2
        maxReplicas: 2
        rayStartParams: {}
        template:
          spec:
            securityContext: *pod-security
            containers:
              - name: ray-worker
                image: climb-rl:0.2.0
                imagePullPolicy: IfNotPresent
                securityContext: *container-security
                resources:
                  requests: {cpu: "8", memory: 16Gi}
                  limits: {cpu: "8", memory: 16Gi}
                env:
                  - {name: OMP_NUM_THREADS, value: "1"}
                volumeMounts:
                  - {name: runs, mountPath: /runs}
                  - {name: dshm, mountPath: /dev/shm}
            volumes:
              - name: runs
                persistentVolumeClaim: {claimName: climb-runs}
              - name: dshm
                emptyDir: {medium: Memory, sizeLimit: 4Gi}
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: climb-runs
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 50Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: climb-tensorboard
  labels: {app: climb-tensorboard}
spec:
  replicas: 1
  selector:
    matchLabels: {app: climb-tensorboard}
  template:
    metadata:
      labels: {app: climb-tensorboard}
    spec:
      securityContext:
        runAsUser: 1000
        runAsGroup: 1000
        runAsNonRoot: true
        fsGroup: 1000
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: tensorboard
          image: climb-rl:0.2.0
          imagePullPolicy: IfNotPresent
          command: [tensorboard, --logdir=/runs, --bind_all, --port=6006]
          securityContext:
            allowPrivilegeEscalation: false
            capabilities: {drop: [ALL]}
          ports:
            - {containerPort: 6006, name: tensorboard}
          readinessProbe:
            httpGet: {path: /, port: 6006}
            initialDelaySeconds: 10
          resources:
            requests: {cpu: 250m, memory: 1Gi}
            limits: {cpu: "1", memory: 2Gi}
          volumeMounts:
            - {name: runs, mountPath: /runs, readOnly: true}
      volumes:
        - name: runs
          persistentVolumeClaim: {claimName: climb-runs}
---
apiVersion: v1
kind: Service
metadata:
  name: climb-tensorboard
spec:
  selector: {app: climb-tensorboard}
  ports:
    - {name: tensorboard, port: 6006, targetPort: 6006}
