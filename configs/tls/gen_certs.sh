#!/usr/bin/env bash
# Makes what a TLS run with access control needs, into OUT_DIR (default ./tls-out):
#   ca.pem / ca-key.pem            the run's certificate authority
#   router.pem / router-key.pem    the router's certificate (CN and SAN: HOST)
#   node.pem / node-key.pem        the certificate every process of the run presents
#                                  (CN asesim-node: the ACL's subject)
#   router.json5                   zenoh config of `asesim router`: TLS listener on
#                                  ENDPOINT, mutual TLS, ACL letting only CN asesim-node
#                                  use the key space asesim/RUN_ID/**, nothing else
#   client.json5                   zenoh config of every process (--zenoh-config):
#                                  client mode, TLS to ENDPOINT with node.pem
# Usage: configs/tls/gen_certs.sh [OUT_DIR] [RUN_ID] [HOST] [PORT]
#        configs/tls/gen_certs.sh --issue OUT_DIR NAME CN
#   The second form issues one more certificate, NAME.pem / NAME-key.pem with common
#   name CN, from the CA already in OUT_DIR (a second set of run nodes, or, in
#   tests/tls.rs, an intruder with a valid certificate whose CN the ACL does not list).
# Needs openssl. Keys are unencrypted: keep OUT_DIR private (chmod 700).
set -euo pipefail
days=30
issue() { # name CN SAN (in the current directory, which holds ca.pem / ca-key.pem)
    openssl req -newkey rsa:2048 -nodes -keyout "$1-key.pem" -out "$1.csr" -subj "/CN=$2" 2>/dev/null
    printf 'subjectAltName=%s\nbasicConstraints=CA:FALSE\nkeyUsage=digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth,clientAuth\n' "$3" > "$1.ext"
    openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -out "$1.pem" \
        -days "$days" -extfile "$1.ext" 2>/dev/null
    rm -f "$1.csr" "$1.ext"
    chmod 600 "$1-key.pem"
}
if [[ "${1:-}" == --issue ]]; then
    [[ $# -eq 4 ]] || { echo "usage: $0 --issue OUT_DIR NAME CN" >&2; exit 2; }
    [[ -f "$2/ca.pem" && -f "$2/ca-key.pem" ]] || { echo "$2: no ca.pem / ca-key.pem (run $0 $2 first)" >&2; exit 1; }
    cd "$2"
    issue "$3" "$4" "DNS:$4"
    echo "gen_certs: $(pwd)/$3.pem (CN $4)"
    exit 0
fi
out="${1:-tls-out}"
run="${2:-oscillator}"
host="${3:-localhost}"
port="${4:-7447}"
mkdir -p "$out"
chmod 700 "$out"
out="$(cd "$out" && pwd)"
san="DNS:$host"
if [[ "$host" =~ ^[0-9.]+$ ]]; then san="IP:$host"; fi
if [[ "$host" == localhost ]]; then san="DNS:localhost,IP:127.0.0.1"; fi
cd "$out"
openssl req -x509 -newkey rsa:2048 -nodes -keyout ca-key.pem -out ca.pem -days "$days" \
    -subj "/CN=asesim test CA" 2>/dev/null
issue router "$host" "$san"
issue node asesim-node "DNS:asesim-node"
chmod 600 ./*-key.pem
ep="tls/$host:$port"
cat > router.json5 <<JSON
{
  mode: "router",
  listen: { endpoints: ["$ep"] },
  scouting: { multicast: { enabled: false } },
  transport: { link: { tls: {
    root_ca_certificate: "$out/ca.pem",
    listen_private_key: "$out/router-key.pem",
    listen_certificate: "$out/router.pem",
    enable_mtls: true,
  } } },
  access_control: {
    enabled: true,
    default_permission: "deny",
    rules: [{
      id: "run-key-space",
      messages: ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                 "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"],
      flows: ["ingress", "egress"],
      permission: "allow",
      key_exprs: ["asesim/$run/**"],
    }],
    subjects: [{ id: "run-nodes", cert_common_names: ["asesim-node"] }],
    policies: [{ rules: ["run-key-space"], subjects: ["run-nodes"] }],
  },
}
JSON
cat > client.json5 <<JSON
{
  mode: "client",
  connect: { endpoints: ["$ep"] },
  scouting: { multicast: { enabled: false } },
  transport: { link: { tls: {
    root_ca_certificate: "$out/ca.pem",
    enable_mtls: true,
    connect_private_key: "$out/node-key.pem",
    connect_certificate: "$out/node.pem",
  } } },
}
JSON
echo "gen_certs: $out (run $run, router $ep)"
