# Sourced by the training scripts (from the repository's root): the stage
# clock, and each built-in site's default team.
started=$SECONDS
stage() { echo "== $1 ($((SECONDS - started)) s)"; }
# The default team of built-in site $1 as AGENTSxINCIDENTS.
default_team() {
  sed -n 's/^defaults = { agents = \([0-9]*\), incidents = \([0-9]*\) }/\1x\2/p' "scenarios/$1.toml"
}
