import json,sys,re
import os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from h import *
a=Admin()
pkg=json.load(open(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'studies', 'demo', 'study.json')))
def up(p, pad=0, slug=None):
    p=dict(p); p['slug']=slug or p['slug']
    data=json.dumps(p).encode()+b' '*pad
    st,h,b=a.upload('/admin/studies',data)
    m=re.search(rb'id="message"[^>]*>([^<]*)<',b); return st, len(data), (m.group(1) if m else b[:100])
print('demo package size', len(json.dumps(pkg)))
print('1.9 MB:', up(pkg, 1_900_000-len(json.dumps(pkg)), 'pad19b'))
print('2.2 MB:', up(pkg, 2_200_000-len(json.dumps(pkg)), 'pad22b'))
# finding 4
e=dict(pkg); e['models']=[]; e['scenes']=[]; e['text_trials']=[] if 'text_trials' in e else None
print('empty:', up(e, slug='empty2'))
d=dict(pkg); d['methods']=pkg['methods']+[pkg['methods'][0]]
print('dup methods:', up(d, slug='dupm'))
t=dict(pkg); t['title']='T'*1_000_000
print('1 MB title:', up(t, slug='bigtitle'))
