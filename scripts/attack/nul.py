import json,sys,re,uuid
import os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import h
from h import *
h.PORT=int(sys.argv[1])
def part(pid):
    st,hs,b=req('GET',f'/s/demo?PROLIFIC_PID={pid}')
    tok=re.search(r'[0-9a-f]{32}',b.decode()).group(0)
    req('POST',f'/api/p/{tok}/consent',{})
    req('POST',f'/api/p/{tok}/register',{"age":30,"gender":"female"})
    prog=json.loads(req('GET',f'/api/p/{tok}')[2])
    return tok,prog
tok,prog=part('nul'+str(uuid.uuid4())[:8])
shape=[t for t in prog['trials'] if t['part']=='shape']
text=[t for t in prog['trials'] if t['part']=='text']
print('NUL in idempotency key:', req('POST',f'/api/p/{tok}/trials',{"idempotency_key":"k\u0000"+str(uuid.uuid4()),"trial_key":shape[0]['key'],"time_ms":1000,"response":{"normal":[0,0.6,0.8]}})[::2])
print('NUL in typed text:', req('POST',f'/api/p/{tok}/trials',{"idempotency_key":str(uuid.uuid4()),"trial_key":text[0]['key'],"time_ms":1000,"response":{"text":"ab\u0000c"}})[::2])
print('NUL in register gender:', req('POST',f'/api/p/{part("nul2"+str(uuid.uuid4())[:6])[0]}/register',{"age":30,"gender":"fe\u0000male"})[::2])
st,hs,b=req('GET','/s/demo?PROLIFIC_PID=x%00y'); print('NUL in panel id:',st,b[:150])
a=Admin(port=h.PORT)
print('NUL in title:', a.post('/admin/studies/demo/settings',{'title':'A\x00B','consent_text':'c','completion_code':'DONE','redirect_url':'','active_timeout_s':'1800'})[::2][0:2])
pkg=json.load(open(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'studies', 'demo', 'study.json'))); pkg['slug']='nulpkg'; pkg['title']='x\u0000y'
st,hs,b=a.upload('/admin/studies',json.dumps(pkg).encode()); print('NUL in package title:',st,b[-400:])
# unmatched api
print('unmatched /api/:', req('GET','/api/nope')[::2])
# re-register after trials
tok2,prog2=part('rereg'+str(uuid.uuid4())[:6])
t=[t for t in prog2['trials'] if t['part']=='shape'][0]
print('trial:',req('POST',f'/api/p/{tok2}/trials',{"idempotency_key":str(uuid.uuid4()),"trial_key":t['key'],"time_ms":1000,"response":{"normal":[0,0.6,0.8]}})[0])
print('re-register after trials:', req('POST',f'/api/p/{tok2}/register',{"age":55,"gender":"male"})[::2])
# key length chars vs bytes
for k in ['é'*100, 'é'*60, 'a'*128,'a'*129]:
    st,_,b=req('POST',f'/api/p/{tok2}/trials',{"idempotency_key":k,"trial_key":t['key'],"time_ms":1000,"response":{"normal":[0,0.6,0.8]}})
    print(f'key of {len(k)} chars / {len(k.encode())} bytes:',st,b[:120])
