# A KubeRay RayCluster for climb-rl, with Ray token authentication, a shared run volume and TensorBoard.
#
# Needs: the KubeRay operator >= v1.5.1 (the first release with spec.authOptions, which Ray >= 2.52 needs
# because it turns token authentication on by default; without it the head stops with "Token
# authentication is enabled but no authentication token was found" and restarts forever), a storage
# class with ReadWriteMany for the PVC (NFS, CephFS, EFS, Filestore, ...), and for the GPU group the
# NVIDIA device plugin.
#
#   docker build -f docker/Dockerfile -t REGISTRY/climb-rl:0.2.0 . && docker push REGISTRY/climb-rl:0.2.0
#   (edit the image: lines below), then
#   kubectl apply -f docker/kuberay-raycluster.yaml
#   kubectl port-forward service/climb-head-svc 8265:8265 &
#   export RAY_AUTH_TOKEN=$(kubectl get secret climb -o jsonpath='{.data.auth_token}' | base64 -d)
#   climb submit default --address http://127.0.0.1:8265 --logdir /runs
#       or: ray job submit --address http://127.0.0.1:8265 -- climb train default --logdir /runs
#   kubectl port-forward service/climb-tensorboard 6006:6006 &   # then http://127.0.0.1:6006
#
# Token: with authOptions.mode token the operator creates the Secret named after the cluster ("climb",
# key auth_token) and sets RAY_AUTH_MODE / RAY_AUTH_TOKEN in every Ray container; clients need the same
# token as RAY_AUTH_TOKEN (above). `climb submit` through the port-forward asks the cluster where its head
# runs, sees a pod, and runs the image's `climb`.
#
# Layout: the head runs the driver (the job entrypoint) and, with num-cpus 0, no actors; rollout workers and
# the learner are placed on the CPU worker group (one RolloutWorker per CPU, workers.cpus_per_worker: 1).
# The GPU group (replicas 0; raise it) hosts the learner when the config says train.device: cuda. Run
# folders (TensorBoard events, checkpoints, videos) go to the volume mounted at /runs on every node: the
# driver writes them on the head, a transfer run's learner reads its source checkpoint there, and a
# resumed job (`--resume /runs/<run>`) finds them there. Pods run as uid/gid 1000 (the image's user) with
# fsGroup 1000, so the volume is writable.
apiVersion: ray.io/v1
kind: RayCluster
metadata:
  name: climb
spec:
  rayVersion: "2.61.0"          # must match the image (constraints.txt pins ray)
  enableInTreeAutoscaling: true
  authOptions:
    mode: token                 # KubeRay >= v1.5.1: creates Secret "climb" (auth_token), sets RAY_AUTH_* env
  headGroupSpec:
    rayStartParams:
      num-cpus: "0"             # keep actors off the head; it runs drivers, the dashboard and the job server
      dashboard-host: "0.0.0.0"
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
            ports:
              - {containerPort: 6379, name: gcs-server}
              - {containerPort: 8265, name: dashboard}
              - {containerPort: 10001, name: client}
            env:
              - {name: MUJOCO_GL, value: egl}
            volumeMounts:
              - {name: runs, mountPath: /runs}
              - {name: dshm, mountPath: /dev/shm}
        volumes:
          - name: runs
            persistentVolumeClaim: {claimName: climb-runs}
          - name: dshm                # Ray's object store; the container default (64 MB) is too small
            emptyDir: {medium: Memory, sizeLimit: 2Gi}
  workerGroupSpecs:
    - groupName: cpu
      replicas: 2
      minReplicas: 1
      maxReplicas: 16
      rayStartParams: {}
      template:
        spec:
          securityContext: *pod-security
          containers:
            - name: ray-worker
              image: climb-rl:0.2.0
              imagePullPolicy: IfNotPresent
              securityContext: *container-security
              resources:      # Ray reads num-cpus from the limit: 8 rollout workers per pod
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
    - groupName: gpu
      replicas: 0
      minReplicas: 0
      maxReplicas: 1
      rayStartParams: {}
      template:
        spec:
          securityContext: *pod-security
          # GPU nodes are usually tainted; the label is the NVIDIA GPU operator's (GKE: cloud.google.com/
          # gke-accelerator, EKS: k8s.amazonaws.com/accelerator); change both to your cluster's.
          nodeSelector:
            nvidia.com/gpu.present: "true"
          tolerations:
            - {key: nvidia.com/gpu, operator: Exists, effect: NoSchedule}
          containers:
            - name: ray-worker
              image: climb-rl:0.2.0-cuda      # built with --build-arg TORCH_INDEX=<a CUDA wheel index>
              imagePullPolicy: IfNotPresent
              securityContext: *container-security
              resources:
                requests: {cpu: "4", memory: 16Gi, nvidia.com/gpu: "1"}
                limits: {cpu: "4", memory: 16Gi, nvidia.com/gpu: "1"}
              volumeMounts:
                - {name: runs, mountPath: /runs}
                - {name: dshm, mountPath: /dev/shm}
          volumes:
            - name: runs
              persistentVolumeClaim: {claimName: climb-runs}
            - name: dshm
              emptyDir: {medium: Memory, sizeLimit: 4Gi}
---
# Shared storage for run folders (the same claim as in kuberay-rayjob.yaml: applying both is harmless).
# ReadWriteMany needs a storage class that offers it; with ReadWriteOnce only pods on one node can mount it.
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
# TensorBoard on the run volume (read-only), on port 6006 of Service climb-tensorboard. It does not
# depend on a Ray cluster being up, so it keeps serving the curves after a RayJob's cluster is gone.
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
