#!/usr/bin/env bash
# The paper's comparison tables in one command (docs/results.md). For each method: train it
# when its model file is missing (every learned method with the same budget, below), export
# it, evaluate it on P1 and P2 (with and without IK) into results/<protocol>/<method>.json,
# then write docs/results.md and docs/images/results-*.png with `avatarposer report`.
# Whatever exists is kept (checkpoints resume, models and results are not redone; a method with
# results on every protocol needs neither its model nor the test sets), so an interrupted run goes
# on where it stopped; delete a file to redo it.
#
#   scripts/results.sh                              # every method
#   METHODS="avatarposer knn" scripts/results.sh    # some of them (the page lists every method
#                                                   # that has results on every protocol)
# Environment: AP (the tool, default build/bin/avatarposer, built with the trainer), THREADS
# (eval worker threads, default 2), RESULTS (default results), OUT and IMAGES (the page and its
# plots, default docs/results.md and docs/images); for smoke runs on other data, P1_DATA,
# P2_DATA, P1_TRACE and P2_TRACE replace the test sets and the plotted takes.
set -euo pipefail
cd "$(dirname "$0")/.."
AP=${AP:-build/bin/avatarposer}
THREADS=${THREADS:-2}
RESULTS=${RESULTS:-results}
OUT=${OUT:-docs/results.md}
IMAGES=${IMAGES:-docs/images}
ALL="shipped shipped-plant unaugmented four-input avatarposer ik-only knn gru vae-hmd no-stabilizer pelvis-regression no-fk-loss streaming"
METHODS=${METHODS:-$ALL}

# The training budget of every learned method of the table (the paper model, the learned
# baselines and the ablations: 1,300 iterations, about an hour per Transformer on an idle core of
# this machine; the GRU and the VAE are much cheaper per iteration). The shipped model
# (models/README.md, `make model`) is trained longer; its row is the file models/ holds.
BUDGET="1,300 iterations of batch 128 (166,400 windows), Adam lr 3e-4 constant, yaw/shift augmentation, 1 CPU thread"
TRAIN_SETS="--set train.iterations=1300 --set train.batch=128 --set train.lr=3e-4"
TRAIN_SETS+=" --set train.lr_step=1000000 --set data.augment=true --set run.threads=1"
TRAIN_SETS+=" --set run.val_every=200 --set run.val_windows=512 --set run.checkpoint_every=100"
TRAIN_SETS+=" --set run.log_every=20"
UNAUGMENTED_BUDGET=${UNAUGMENTED_BUDGET:-"the rig-frame model of commit 3de3b03 (10,000 iterations, Adam lr 3e-4 halved at 6,000 and 7,200, twist and velocity loss from 8,000, weights averaged over the last 1,000) fine-tuned on the canonical-frame takes for 1,600 iterations of batch 128 (204,800 windows), Adam lr 1.5e-4 halved at 1,000, yaw/shift augmentation, head and wrist twist of up to 60 deg turning at up to 120 deg/s, velocity loss of weight 1, weights averaged from 1,000, 2 CPU threads (make model-canonical); output filter chosen on validation"}
TRAIN_SETS+=" --set data.train=data/prepared/p1-train.apds#train"
TRAIN_SETS+=" --set data.val=data/prepared/p1-train.apds#val"

# The protocols: test set and the take whose per-frame errors the report plots (chosen by
# name before any result was seen: a walk in P1, a martial-arts take in P2).
PROTOCOLS="p1 p2"
P1_DATA=${P1_DATA:-data/prepared/p1-test.apds}
P2_DATA=${P2_DATA:-data/prepared/p2-cmu.apds}
P1_TRACE=${P1_TRACE:-dataset-1/dataset-1_walk_proud_002.bvh}
P2_TRACE=${P2_TRACE:-martial/04.bvh}
P1_DATA4=${P1_DATA4:-data/prepared/p1-test-4.apds}
P2_DATA4=${P2_DATA4:-data/prepared/p2-cmu-4.apds}
# The test set of protocol $1 for method $2 (its four-tracker version for a four-input method).
data_of() {
  local four=""
  [ -n "${2:-}" ] && [ "$(field "$2" 7)" = 4 ] && four=4
  case $1$four in p1) echo "$P1_DATA" ;; p2) echo "$P2_DATA" ;; p14) echo "$P1_DATA4" ;; p24) echo "$P2_DATA4" ;; esac
}
trace_of() { case $1 in p1) echo "$P1_TRACE" ;; p2) echo "$P2_TRACE" ;; esac; }

# Per method: label | kind | training (config and overrides; "" = not trained) | eval options
# | ablated method | the paper's claim it tests | trackers (4: the four-tracker test sets).
method() {
  local P=configs/avatarposer-paper.json
  case $1 in
    shipped) echo "AvatarPoser, shipped (streaming, augmented for people and devices)|ours||--model models/avatarposer.safetensors|||" ;;
    shipped-plant) echo "AvatarPoser, shipped, feet planted (--floor plant)|ours||--model models/avatarposer.safetensors --floor plant|||" ;;
    unaugmented) echo "AvatarPoser, unaugmented (best on its own source; not the default)|ours||--model models/avatarposer-unaugmented.safetensors|||" ;;
    four-input) echo "AvatarPoser, four inputs (+ pelvis tracker; not ranked)|ours||--model models/avatarposer-4input.safetensors|||4" ;;
    avatarposer) echo "AvatarPoser (paper model)|ours|$P||||" ;;
    ik-only) echo "IK only (Final IK's role)|baseline||--method ik-only|||" ;;
    knn) echo "KNN (CoolMoves)|baseline||--method knn --knn-data data/prepared/p1-train.apds#train|||" ;;
    gru) echo "GRU (LoBSTR)|baseline|configs/lobstr-gru.json||||" ;;
    vae-hmd) echo "VAE-HMD|baseline|configs/vae-hmd.json||||" ;;
    no-stabilizer) echo "No Stabilizer (orientation from the head)|ablation|$P --set model.stabilizer=false||avatarposer|the Stabilizer helps|" ;;
    pelvis-regression) echo "Pelvis position regressed|ablation|$P --set model.predict_translation=true||avatarposer|placing the body under the head beats regressing the pelvis position|" ;;
    no-fk-loss) echo "No FK loss|ablation|$P --set loss.w_fk=0||avatarposer|the FK loss helps|" ;;
    streaming) echo "Streaming variant (causal)|ablation|configs/avatarposer-streaming.json||avatarposer||" ;;
    *) echo "results.sh: unknown method '$1' (known: $ALL)" >&2; return 1 ;;
  esac
}
field() { method "$1" | cut -d'|' -f"$2"; }

# The protocols on which method $1 has no results yet.
missing() { for p in $PROTOCOLS; do [ -f "$RESULTS/$p/$1.json" ] || echo "$p"; done; }

[ -x "$AP" ] || { echo "results.sh: no $AP (make, or set AP=)" >&2; exit 1; }
for m in $METHODS; do method "$m" >/dev/null; done
for m in $METHODS; do
  for p in $(missing "$m"); do
    [ -f "$(data_of "$p" "$m")" ] || { echo "results.sh: no $(data_of "$p" "$m") (make prepared prepared-4)" >&2; exit 1; }
  done
done
mkdir -p models/table runs/table
for p in $PROTOCOLS; do mkdir -p "$RESULTS/$p"; done

for m in $METHODS; do
  todo=$(missing "$m")
  [ -n "$todo" ] || { echo "== $m: results exist on every protocol"; continue; }
  train=$(field "$m" 3)
  eval_opts=$(field "$m" 4)
  if [ -n "$train" ]; then
    model=models/table/$m.safetensors
    if [ ! -f "$model" ]; then
      echo "== $m: training ($BUDGET)"
      # shellcheck disable=SC2086  # the config and --set options are words on purpose
      "$AP" train --config $train $TRAIN_SETS --set run.out_dir=runs/table/$m
      "$AP" export --checkpoint "runs/table/$m/checkpoint" --out "$model" --fp16
    fi
    eval_opts="--model $model"
  fi
  for p in $todo; do
    out=$RESULTS/$p/$m.json
    echo "== $m on $p"
    # shellcheck disable=SC2086
    "$AP" eval $eval_opts --data "$(data_of "$p" "$m")" --ik both --trace "$(trace_of "$p")" \
      -j "$THREADS" --json "$out"
  done
done

# methods.json: every method (in table order) that has results on every protocol.
entries=()
for m in $ALL; do
  have=1
  for p in $PROTOCOLS; do [ -f "$RESULTS/$p/$m.json" ] || have=0; done
  [ $have = 1 ] || continue
  train=$(field "$m" 3)
  eval_opts=$(field "$m" 4)
  budget="none (not trained)"
  train_cmd=""
  model_file=""
  case $m in
    shipped)
      budget="the unaugmented model + 2,500 iterations with every augmentation, in two runs (1,000, then 1,500 at lr 5e-5); output filter chosen on validation (models/README.md)"
      train_cmd="make model  # = make model-unaugmented, then make model-augmented; models/README.md"
      model_file=models/avatarposer.safetensors ;;
    shipped-plant)
      budget="the shipped file, run with --floor plant (feet held where they stand, easing after the pose over 0.5 s; docs/ik.md)"
      train_cmd="make model  # the shipped file; models/README.md"
      model_file=models/avatarposer.safetensors ;;
    unaugmented)
      budget=$UNAUGMENTED_BUDGET
      train_cmd="make model-canonical  # models/README.md"
      model_file=models/avatarposer-unaugmented.safetensors ;;
    four-input)
      budget="the augmented model widened to 72 inputs + 1,000 iterations with every augmentation (models/README.md)"
      train_cmd="make model-4input  # models/README.md"
      model_file=models/avatarposer-4input.safetensors ;;
    knn) budget="none: an index of the P1 training windows (p1-train.apds#train)" ;;
  esac
  if [ -n "$train" ]; then
    budget=$BUDGET
    model_file=models/table/$m.safetensors
    train_cmd="avatarposer train --config $train $TRAIN_SETS --set run.out_dir=runs/table/$m
avatarposer export --checkpoint runs/table/$m/checkpoint --out $model_file --fp16"
    eval_opts="--model $model_file"
  fi
  eval_cmd="avatarposer eval $eval_opts --data $(data_of p1 "$m") --ik both --json $RESULTS/p1/$m.json  # P2: --data $(data_of p2 "$m")"
  entries+=("$(jq -n --arg name "$m" --arg lbl "$(field "$m" 1)" --arg kind "$(field "$m" 2)" \
    --arg budget "$budget" --arg train "$train_cmd" --arg model "$model_file" \
    --arg eval "$eval_cmd" --arg of "$(field "$m" 5)" --arg claim "$(field "$m" 6)" \
    --arg inputs "$(field "$m" 7)" \
    '{"name": $name, "label": $lbl, "kind": $kind, "budget": $budget, "train": $train,
      "model": $model, "eval": $eval} + (if $of == "" then {} else {"of": $of} end)
      + (if $claim == "" then {} else {"claim": $claim} end)
      + (if $inputs == "" then {} else {"inputs": ($inputs | tonumber)} end)')")
done
[ ${#entries[@]} -gt 0 ] || { echo "results.sh: no method has results on every protocol" >&2; exit 1; }
printf '%s\n' "${entries[@]}" | jq -s '{methods: .}' >"$RESULTS/methods.json.tmp"
mv "$RESULTS/methods.json.tmp" "$RESULTS/methods.json"

NOTES=${NOTES:-docs/results-discussion.md}
notes_opt=()
[ -f "$NOTES" ] && notes_opt=(--notes "$NOTES")
"$AP" report --results "$RESULTS" --out "$OUT" --images "$IMAGES" --command "scripts/results.sh" \
  "${notes_opt[@]}"
