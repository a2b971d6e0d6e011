#!/usr/bin/env bash
# Makes the PKI of a secure Footfall deployment (docs/security.md) with openssl:
#
#   scripts/make_pki.sh OUT_DIR ROUTER_IP [ROUTER_IP...]
#
# OUT_DIR/ca.pem, ca.key              the deployment's CA (keep ca.key offline)
# OUT_DIR/router.pem, router.key      the router's certificate: CN router, an IP SAN per ROUTER_IP
#                                      (clients verify the name they connect to), serverAuth
# OUT_DIR/<node>.pem, <node>.key      one per node, CN = the node's identity in the router's access
#                                      control (config/zenoh/secure/router.json5), clientAuth
# OUT_DIR/zenoh/<name>.json5          config/zenoh/secure/<name>.json5 with the paths set to OUT_DIR
#                                      and ROUTER_HOST to the first ROUTER_IP
#
# Nodes: FOOTFALL_PKI_NODES (default "controller planner recorder sim operator"); validity:
# FOOTFALL_PKI_DAYS (default 825); the CA's name: FOOTFALL_PKI_CA (default "Footfall CA").
# Keys are EC P-256 (PKCS#8), mode 600. It refuses an OUT_DIR that already holds a CA.
set -euo pipefail

if [ $# -lt 2 ]; then
  sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 2
fi
out=$1
shift
for ip in "$@"; do
  [[ $ip =~ ^[0-9]+\.[0-9]+\.[0-9]+\.[0-9]+$ || $ip == *:* ]] || { echo "not an IP address: $ip" >&2; exit 2; }
done
repo=$(cd "$(dirname "$0")/.." && pwd)
nodes=${FOOTFALL_PKI_NODES:-controller planner recorder sim operator}
days=${FOOTFALL_PKI_DAYS:-825}
ca_name=${FOOTFALL_PKI_CA:-Footfall CA}

mkdir -p "$out"
out=$(cd "$out" && pwd)
[ -e "$out/ca.pem" ] && { echo "$out already holds a CA (ca.pem): refusing to overwrite" >&2; exit 1; }
umask 077
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

key() { openssl genpkey -quiet -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1"; }

key "$out/ca.key"
openssl req -new -x509 -key "$out/ca.key" -subj "/CN=$ca_name" -days "$days" -sha256 \
  -addext "basicConstraints=critical,CA:TRUE,pathlen:0" \
  -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -addext "subjectKeyIdentifier=hash" -out "$out/ca.pem"

# sign NAME EKU SAN: NAME.key and NAME.pem signed by the CA.
sign() {
  local name=$1 eku=$2 san=$3
  key "$out/$name.key"
  openssl req -new -key "$out/$name.key" -subj "/CN=$name" -out "$tmp/$name.csr"
  cat >"$tmp/$name.ext" <<EOF
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=$eku
subjectAltName=$san
authorityKeyIdentifier=keyid
subjectKeyIdentifier=hash
EOF
  openssl x509 -req -in "$tmp/$name.csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" -days "$days" -sha256 \
    -set_serial "0x$(openssl rand -hex 16)" -extfile "$tmp/$name.ext" -out "$out/$name.pem" 2>/dev/null
  openssl verify -CAfile "$out/ca.pem" "$out/$name.pem" >/dev/null
}

san="DNS:router"
for ip in "$@"; do san="$san,IP:$ip"; done
sign router serverAuth "$san"
for n in $nodes; do
  [[ $n =~ ^[a-z][a-z0-9_-]*$ && $n != router ]] || { echo "bad node name: $n" >&2; exit 2; }
  sign "$n" clientAuth "DNS:$n"
done
chmod 644 "$out"/*.pem

# The profile's configs with this directory's paths and the router's first address.
host=$1
[[ $host == *:* ]] && host="[$host]"
mkdir -p "$out/zenoh"
for f in "$repo"/config/zenoh/secure/*.json5; do
  sed -e "s|/etc/footfall/pki|$out|g" -e "s|ROUTER_HOST|$host|g" "$f" >"$out/zenoh/$(basename "$f")"
done
chmod 755 "$out/zenoh"
chmod 644 "$out"/zenoh/*.json5

echo "PKI in $out: CA \"$ca_name\", router ($*), nodes: $nodes" >&2
