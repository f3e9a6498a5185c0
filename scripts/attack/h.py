"""Tiny HTTP helpers for scripts/attack (stdlib only): requests from a chosen source
address, and a logged-in dashboard session."""
import http.client, json, re, urllib.parse
import os
HOST='127.0.0.1'; PORT=int(os.environ.get('DIAPHANE_PORT', '8091'))
SOURCE=None
def req(method, path, body=None, headers=None, port=None):
    c=http.client.HTTPConnection(HOST, port or PORT, timeout=60, source_address=(SOURCE,0) if SOURCE else None)
    h=dict(headers or {})
    if isinstance(body,(dict,list)): body=json.dumps(body).encode(); h.setdefault('Content-Type','application/json')
    if isinstance(body,str): body=body.encode()
    c.request(method, path, body=body, headers=h)
    r=c.getresponse(); data=r.read(); c.close()
    hs=dict(r.getheaders()); hs['set-cookie']='; '.join(r.msg.get_all('Set-Cookie') or [])
    return r.status, hs, data
def cookies(hs):
    return hs.get('set-cookie') or hs.get('Set-Cookie') or ''
class Admin:
    def __init__(s, email='a@x.org', pw='r16 password 123456', port=None):
        s.port=port
        st,h,b=req('GET','/admin/login',port=port)
        lc=re.search(r'(diaphane_login=[^;]+)',cookies(h)).group(1)
        csrf=re.search(r'name="csrf" value="([^"]+)"',b.decode()).group(1)
        st,h,b=req('POST','/admin/login',urllib.parse.urlencode({'csrf':csrf,'email':email,'password':pw,'next':'/admin'}),
                   {'Content-Type':'application/x-www-form-urlencoded','Cookie':lc},port=port)
        assert st==303,(st,b)
        s.cookie=re.search(r'(diaphane_admin=[^;]+)',cookies(h)).group(1)
        st,h,b=req('GET','/admin',headers={'Cookie':s.cookie},port=port)
        s.csrf=re.search(r'name="csrf" value="([^"]+)"',b.decode()).group(1)
    def get(s,p): return req('GET',p,headers={'Cookie':s.cookie},port=s.port)
    def post(s,p,fields):
        f=dict(fields); f['csrf']=s.csrf
        return req('POST',p,urllib.parse.urlencode(f),{'Content-Type':'application/x-www-form-urlencoded','Cookie':s.cookie},port=s.port)
    def upload(s,p,data,name='study.json'):
        bd='xyzBOUNDARY123'
        body=(f'--{bd}\r\nContent-Disposition: form-data; name="csrf"\r\n\r\n{s.csrf}\r\n--{bd}\r\n'
              f'Content-Disposition: form-data; name="package"; filename="{name}"\r\nContent-Type: application/json\r\n\r\n').encode()+data+f'\r\n--{bd}--\r\n'.encode()
        return req('POST',p,body,{'Content-Type':f'multipart/form-data; boundary={bd}','Cookie':s.cookie},port=s.port)
